"""Opening and reading a video file or a camera (real OpenCV decoding of a file written here)."""

import numpy as np
import pytest

from stadnet_keras.video import VideoSource, iter_frames, read_video, video_info, write_video

FRAMES, HEIGHT, WIDTH = 7, 48, 64


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 7-frame MJPG clip at 12 fps whose frame i is uniformly 30 * i bright."""
    frames = [np.full((HEIGHT, WIDTH, 3), 30 * index, np.uint8) for index in range(FRAMES)]
    return write_video(tmp_path_factory.mktemp("video") / "clip.avi", frames, fps=12.0)


def _brightness(frames):
    return [int(round(float(frame.mean()) / 30)) for frame in frames]


def test_a_file_reports_its_rate_size_and_count_and_gives_its_frames_in_order(clip):
    with VideoSource(clip) as video:
        assert (video.is_camera, video.name, video.fps) == (False, str(clip), 12.0)
        assert (video.width, video.height, video.frame_count) == (WIDTH, HEIGHT, FRAMES)
        assert video.expected_frames() == FRAMES and video.expected_frames(3) == 3 and video.expected_frames(99) == FRAMES
        first = video.first_frame()
        assert first.shape == (HEIGHT, WIDTH, 3) and first.dtype == np.uint8 and video.first_frame() is first
        frames = list(video.frames())
    assert frames[0] is first and _brightness(frames) == list(range(FRAMES))  # the first frame is not lost
    assert _brightness(iter_frames(clip, max_frames=4)) == [0, 1, 2, 3]
    assert video_info(clip) == read_video(clip)[1]
    assert video_info(clip).frame_count == FRAMES


def test_a_file_named_like_a_camera_index_is_a_file_unless_cameras_are_allowed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"^0: video file not found\. Received: a path that does not exist$"):
        VideoSource("0")
    with pytest.raises(ValueError, match=r"^camera 97: OpenCV cannot open this camera index\. Received: a camera"):
        VideoSource(" 97 ", allow_camera=True)


def test_bad_sources_are_one_line_errors(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.avi: video file not found \(give a camera index like 0, or a video "
                                         r"file\)\. Received: a path that does not exist"):
        VideoSource(tmp_path / "missing.avi", allow_camera=True)
    broken = tmp_path / "broken.avi"
    broken.write_bytes(b"not a video")
    with pytest.raises(ValueError, match=r"broken\.avi: OpenCV cannot open this video\. Received: an unreadable"):
        VideoSource(broken)


def test_an_empty_stream_has_no_first_frame(clip):
    with VideoSource(clip) as video:
        list(video.frames())
        assert video.read() is None
        with pytest.raises(ValueError, match=r"clip\.avi: no frame could be read\. Received: an empty stream"):
            video.first_frame()


def test_read_image_gives_rgb_and_alpha_and_a_one_line_error(tmp_path):
    import cv2

    from stadnet_keras.video import read_image

    bgra = np.zeros((4, 6, 4), np.uint8)
    bgra[..., 0], bgra[..., 3] = 255, 7  # blue, alpha 7
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    cv2.imwrite(str(tmp_path / "grey.png"), np.full((3, 5), 90, np.uint8))
    rgb, alpha = read_image(tmp_path / "a.png")
    assert rgb.shape == (4, 6, 3) and rgb[0, 0].tolist() == [0, 0, 255] and alpha.tolist() == [[7] * 6] * 4
    grey, no_alpha = read_image(tmp_path / "grey.png")
    assert grey.shape == (3, 5, 3) and (grey == 90).all() and no_alpha is None
    (tmp_path / "bad.jpg").write_bytes(b"no image")
    with pytest.raises(ValueError, match=r"bad.jpg: could not read the image. Received: "):
        read_image(tmp_path / "bad.jpg")
