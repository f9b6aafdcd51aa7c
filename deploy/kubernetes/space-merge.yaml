# Merge the shards that space-shards.yaml wrote to /data/shard-* into /data/merged (for
# reproduce: report.md, results.json, plots/). `space merge` refuses a missing or repeated
# shard, so apply this only once job/space-shards is complete.
apiVersion: batch/v1
kind: Job
metadata:
  name: space-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: space-rs:latest
          command: ["/bin/sh", "-c"]
          args: ["exec space merge /data/shard-* --out /data/merged"]
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: space-run}
