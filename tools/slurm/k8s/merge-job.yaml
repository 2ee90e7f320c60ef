# The merge of prepare-job.yaml's 8 shards, applied only once that Job is complete:
#   kubectl wait --for=condition=complete --timeout=24h job/stadnet-prepare-isogd && kubectl apply -f merge-job.yaml
# (a Job with a failed index never becomes complete: the wait times out and nothing is merged;
# `stadnet merge` itself refuses unless shards 1..8 are all there). Validated offline against the Kubernetes
# 1.33 API schema (tests/test_slurm_scripts.py); never applied to a cluster here.
apiVersion: batch/v1
kind: Job
metadata:
  name: stadnet-merge-isogd
spec:
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: merge
          image: registry.example.org/stadnet-keras:latest
          command: ["/bin/sh", "-c"]
          args: ["stadnet merge --out /work/isogd/features.h5 /work/isogd/features.shard-*-of-8.h5"]
          volumeMounts:
            - {name: work, mountPath: /work/isogd}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: isogd-features}
