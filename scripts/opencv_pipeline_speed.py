"""Speed anchor for the pixel pipeline: the same stages written with OpenCV's C++
kernels (through its Python bindings), single-threaded by default.

Needs Python 3 with OpenCV and NumPy, the only modules it imports besides the
standard library:

    python3 -m pip install opencv-python-headless numpy

Run from the crate root after `cargo bench --bench detect` has written its frames:

    python3 scripts/opencv_pipeline_speed.py target/bench-frames/flight [threads]

or on the real-photograph frames of the `photo-frames` bench group (the first 40
PNGs of the folder; their .toml sidecars are not read):

    python3 scripts/opencv_pipeline_speed.py target/photo-frames 1

Stages timed per frame: RGB->HSV, equalizeHist on V, red gamut (hue wraps) with
inRange on H, S and equalised V, connectedComponentsWithStats (8-connected) which
yields each blob's area and centroid. Prints the median and p90 milliseconds per
frame. Compare with the crate's own figure on the same frames, in the same run.
"""
import glob, os, sys, time
import numpy as np
import cv2


def gamut_mask(rgb, lo_h=340, hi_h=20, smin=0.40, vmin=0.25):
    h, s, v = cv2.split(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV))  # H is 0..179 (degrees / 2)
    v = cv2.equalizeHist(v)
    lo, hi = lo_h // 2, hi_h // 2
    hm = cv2.bitwise_or(cv2.inRange(h, lo, 180), cv2.inRange(h, 0, hi)) if lo > hi else cv2.inRange(h, lo, hi)
    sm = cv2.inRange(s, int(smin * 255), 255)
    vm = cv2.inRange(v, int(vmin * 255), 255)
    return cv2.bitwise_and(hm, cv2.bitwise_and(sm, vm))


def main():
    d = sys.argv[1]
    cv2.setNumThreads(int(sys.argv[2]) if len(sys.argv) > 2 else 1)
    paths = sorted(glob.glob(os.path.join(d, '*.png')))[:40]
    if not paths:
        sys.exit('no PNG frames in %s' % d)
    frames = [cv2.cvtColor(cv2.imread(p), cv2.COLOR_BGR2RGB) for p in paths]
    ts = []
    for _ in range(5):
        for f in frames:
            t0 = time.perf_counter()
            m = gamut_mask(f)
            cv2.connectedComponentsWithStats(m, connectivity=8)
            ts.append(time.perf_counter() - t0)
    ts = np.array(ts) * 1000
    h, w = frames[0].shape[:2]
    print('opencv pipeline: median %.3f ms, p90 %.3f ms per %dx%d frame, threads=%d, %d frames'
          % (np.median(ts), np.percentile(ts, 90), w, h, cv2.getNumThreads(), len(frames)))


main()
