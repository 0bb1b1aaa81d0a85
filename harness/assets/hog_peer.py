"""OpenCV HOG people detector as a same-run peer for `placectl bench detect`.

Usage: hog_peer.py UPSCALE REPEATS IMAGE... Runs cv2.HOGDescriptor's default people detector
with detectMultiScale(winStride=(8,8), padding=(8,8), scale=1.05) on one thread, on each image
(upscaled by UPSCALE first, inside the timing), REPEATS times after one warm-up, and prints one
JSON object: per-frame median milliseconds and the boxes (in original image coordinates).
"""
import json
import sys
import time

import cv2

cv2.setNumThreads(1)
up = float(sys.argv[1])
repeats = max(1, int(sys.argv[2]))
hog = cv2.HOGDescriptor()
hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
out = {"opencv": cv2.__version__, "upscale": up, "frames": []}
for path in sys.argv[3:]:
    img = cv2.imread(path)
    if img is None:
        print(json.dumps({"error": "cannot read " + path}))
        sys.exit(2)
    hog.detectMultiScale(img if up == 1.0 else cv2.resize(img, None, fx=up, fy=up), winStride=(8, 8), padding=(8, 8), scale=1.05)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        src = img if up == 1.0 else cv2.resize(img, None, fx=up, fy=up, interpolation=cv2.INTER_LINEAR)
        rects, weights = hog.detectMultiScale(src, winStride=(8, 8), padding=(8, 8), scale=1.05)
        times.append((time.perf_counter() - t0) * 1000.0)
    ms = sorted(times)[len(times) // 2]
    boxes = [[float(x) / up, float(y) / up, float(w) / up, float(h) / up, float(s)] for (x, y, w, h), s in zip(rects, list(weights.ravel()) if len(rects) else [])]
    out["frames"].append({"path": path, "ms": ms, "boxes": boxes})
print(json.dumps(out))
