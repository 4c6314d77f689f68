# Render a cohort as a Kubernetes Indexed Job: pod k (JOB_COMPLETION_INDEX,
# 0-based) renders shard k+1 of `completions`. The image needs the volgraph
# binary and a Vulkan driver (Mesa's lavapipe on CPU nodes, or the node's GPU
# driver); the cases, template and data come from the volume `cohort`.
#
#   kubectl apply -f examples/cluster/k8s-indexed-job.yaml
#
# A failed pod is retried (backoffLimitPerIndex) and skips the rows already
# rendered. Reports: /cohort/out/report.shard-*-of-8.jsonl.
apiVersion: batch/v1
kind: Job
metadata:
  name: volgraph-cohort
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: batch
          image: registry.example.org/volgraph:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              volgraph batch /cohort/template.toml
              --cases /cohort/cases.csv
              --out /cohort/out
              --shard "$((JOB_COMPLETION_INDEX + 1))/8"
          resources:
            requests: { cpu: "4", memory: 8Gi }
          volumeMounts:
            - { name: cohort, mountPath: /cohort }
      volumes:
        - name: cohort
          persistentVolumeClaim: { claimName: volgraph-cohort }
