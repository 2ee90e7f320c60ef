# All of IsoGD in n = 8 shards as a Kubernetes Indexed Job: pod k runs `stadnet prepare --shard k+1/8`
# (JOB_COMPLETION_INDEX is 0-based like SLURM_ARRAY_TASK_ID, --shard is 1-based). All pods write to
# one ReadWriteMany volume; merge-job.yaml joins the shards once this Job is complete.
# Validated offline against the Kubernetes 1.33 API schema (tests/test_slurm_scripts.py, kubernetes-validate);
# needs Kubernetes >= 1.28 (backoffLimitPerIndex). Never applied to a cluster here. Change n in three
# places: completions, parallelism and --shard .../n (and -of-n in merge-job.yaml).
apiVersion: batch/v1
kind: Job
metadata:
  name: stadnet-prepare-isogd
spec:
  completionMode: Indexed
  completions: 8            # n shards
  parallelism: 8            # machines at once
  backoffLimitPerIndex: 3   # a failed shard is retried alone (it resumes)
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: prepare
          image: registry.example.org/stadnet-keras:latest   # `make install` in the image
          resources:
            requests: {cpu: "16", memory: 32Gi}
            limits: {nvidia.com/gpu: 1}                      # only used with --embed
          command: ["/bin/sh", "-c"]
          args:
            - >-
              stadnet prepare --isogd /data/IsoGD --split paper --config chalearn
              --out /work/isogd/features.h5
              --shard $((JOB_COMPLETION_INDEX + 1))/8 --workers auto --allow-failures --no-progress
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: work, mountPath: /work/isogd}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: isogd-videos}
        - name: work
          persistentVolumeClaim: {claimName: isogd-features}   # ReadWriteMany
