# A placed model bank built by K pods of a Kubernetes Indexed Job, then merged by a second Job.
#
#   kubectl apply -f deploy/cluster/bank-build-job.yaml
#   kubectl wait --for=condition=complete --timeout=4h job/placed-bank-merge
#
# Pod i of the Indexed Job (JOB_COMPLETION_INDEX = i) builds the map frames at positions i mod K
# of the lap (`--shard i/K`) into its own work folder on the shared volume,
# $OUT/shard-i.bank.work/, and marks itself done ($OUT/shard-i.done). A pod that is evicted or
# fails is retried and resumes where it stopped (finished models are kept). The merge Job waits
# for the K markers, joins the shards into $OUT/bank.bank and verifies it.
#
# K appears three times and must agree: completions, parallelism (at most K) and the K variable
# of both Jobs. The image must have `placectl` on PATH; the data and the generic model must be
# on the shared volume. For PETS set DATA=/shared/data/pets09-s2l1 and LAPS=1-397,398-795.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: placed-shared
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 50Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: placed-bank-build
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 24
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: shard
          image: placed:latest
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              mkdir -p "$OUT"
              placectl bank build --data "$DATA" ${LAPS:+--laps "$LAPS"} --lap "$LAP" --n "$N" --place "$PLACE" --rounds "$ROUNDS" --generic "$GENERIC" --shard "$JOB_COMPLETION_INDEX/$K" --out "$OUT/shard-$JOB_COMPLETION_INDEX.bank"
              touch "$OUT/shard-$JOB_COMPLETION_INDEX.done"
          env:
            - { name: K, value: "8" }
            - { name: DATA, value: /shared/data/route }
            - { name: LAPS, value: "" }
            - { name: LAP, value: "1" }
            - { name: N, value: "10" }
            - { name: PLACE, value: time }
            - { name: ROUNDS, value: "20" }
            - { name: GENERIC, value: /shared/models/generic.model }
            - { name: OUT, value: /shared/banks/route-time-n10 }
            - { name: RAYON_NUM_THREADS, value: "2" }
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { memory: 6Gi }
          volumeMounts:
            - { name: shared, mountPath: /shared }
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: placed-shared
---
apiVersion: batch/v1
kind: Job
metadata:
  name: placed-bank-merge
spec:
  backoffLimit: 3
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: merge
          image: placed:latest
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              from=""
              i=0
              while [ "$i" -lt "$K" ]; do
                waited=0
                until [ -e "$OUT/shard-$i.done" ]; do
                  if [ "$waited" -ge "$WAIT_SECONDS" ]; then echo "shard $i/$K not done after ${WAIT_SECONDS}s" >&2; exit 1; fi
                  sleep 10; waited=$((waited + 10))
                done
                from="$from --from $OUT/shard-$i.bank.work"
                i=$((i + 1))
              done
              placectl bank merge --data "$DATA" ${LAPS:+--laps "$LAPS"} --lap "$LAP" --generic "$GENERIC" --place "$PLACE-n$N" $from --out "$OUT/bank.bank"
              placectl bank verify "$OUT/bank.bank"
          env:
            - { name: K, value: "8" }
            - { name: DATA, value: /shared/data/route }
            - { name: LAPS, value: "" }
            - { name: LAP, value: "1" }
            - { name: N, value: "10" }
            - { name: PLACE, value: time }
            - { name: GENERIC, value: /shared/models/generic.model }
            - { name: OUT, value: /shared/banks/route-time-n10 }
            - { name: WAIT_SECONDS, value: "14400" }
          resources:
            requests: { cpu: "1", memory: 2Gi }
          volumeMounts:
            - { name: shared, mountPath: /shared }
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: placed-shared
