"""``python -m stadnet_keras``: the ``stadnet`` command."""

from stadnet_keras.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
