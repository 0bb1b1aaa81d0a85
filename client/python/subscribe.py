#!/usr/bin/env python3
"""Example client: read placed's detections from shared memory with the iceoryx2 PyPI package.

    pip install iceoryx2==0.10.0
    python3 client/python/subscribe.py --namespace placed --camera cam0 [--csv out.csv]

Prints one line per frame; with --csv writes frame,x,y,w,h,score (the format of
`placectl detect`) and with --models frame,model_frame,flags. Stops after --count results, after
--idle-timeout seconds without one, or on Ctrl-C / SIGTERM.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import iceoryx2 as iox2  # noqa: E402

from placed_client import NO_ID, Detections, service_names  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--namespace", default="placed")
    ap.add_argument("--camera", default="cam0")
    ap.add_argument("--count", type=int, default=0)
    ap.add_argument("--idle-timeout", type=float, default=0.0)
    ap.add_argument("--csv")
    ap.add_argument("--models")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    name = iox2.ServiceName.new(service_names(a.namespace, a.camera)["detections"])
    service = node.service_builder(name).publish_subscribe(Detections).open_or_create()
    subscriber = service.subscriber_builder().create()
    event = node.service_builder(name).event().open_or_create()
    listener = event.listener_builder().create()

    rows, models = [], []
    got, last = 0, time.monotonic()
    try:
        while a.count == 0 or got < a.count:
            sample = subscriber.receive()
            if sample is None:
                if a.idle_timeout and time.monotonic() - last > a.idle_timeout:
                    break
                # Sleep until the daemon notifies (or 50 ms pass).
                listener.timed_wait(iox2.Duration.from_millis(50))
                continue
            # Copy the result out of shared memory and release the sample at once: a subscriber
            # may hold only a few samples (iceoryx2's max borrows), and Python's garbage
            # collector does not say when it would release it.
            d = Detections.from_buffer_copy(sample.payload().contents)
            sample.delete()
            got, last = got + 1, time.monotonic()
            if d.version != 1:
                print(f"unknown wire version {d.version}", file=sys.stderr)
                continue
            frame = d.frame_sequence if d.frame_id == NO_ID else d.frame_id
            boxes = d.valid_boxes()
            for b in boxes:
                rows.append(f"{frame},{b.x:.2f},{b.y:.2f},{b.w:.2f},{b.h:.2f},{b.score:.5f}")
            model = "fallback" if d.model_frame == NO_ID else str(d.model_frame)
            models.append(f"{frame},{model},{d.flags}")
            if not a.quiet:
                print(f"frame {frame} model {model} boxes {len(boxes)}")
    except KeyboardInterrupt:
        pass
    if a.csv:
        with open(a.csv + ".tmp", "w") as f:
            f.write("frame,x,y,w,h,score\n" + "".join(r + "\n" for r in rows))
        os.replace(a.csv + ".tmp", a.csv)
    if a.models:
        with open(a.models + ".tmp", "w") as f:
            f.write("frame,model_frame,flags\n" + "".join(r + "\n" for r in models))
        os.replace(a.models + ".tmp", a.models)
    print(f"{got} results", file=sys.stderr)


if __name__ == "__main__":
    main()
