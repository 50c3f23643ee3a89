"""MediaPipe's own video mode on the frames egohafl tracks, for `egohafl bench long`'s comparison.

Decodes VIDEO with OpenCV, scales each frame to the annotation size (short side SHORT_SIDE, never up,
bilinear, as egohafl's decoder does), runs `mediapipe.solutions.hands` in video mode
(static_image_mode=False, model_complexity=1, max_num_hands=2, the default 0.5 thresholds) on every
frame in [START, END) seconds, and prints one JSON line: frames, frames with a hand, hands, and the
process CPU seconds spent in `Hands.process` per frame. Run it pinned to one core
(`taskset -c 0`) for a one-thread figure. Needs mediapipe==0.10.21 (its own virtual environment:
it pins protobuf and numpy below what the test tools need).
"""

import json
import sys
import time

import cv2
import mediapipe as mp


def main():
    video, short_side = sys.argv[1], int(sys.argv[2])
    start = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    end = float(sys.argv[4]) if len(sys.argv) > 4 else float("inf")
    cap = cv2.VideoCapture(video)
    if not cap.isOpened():
        sys.exit(f"cannot open {video}")
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    scale = min(1.0, short_side / min(w, h))
    size = (round(w * scale), round(h * scale))
    if start > 0:
        cap.set(cv2.CAP_PROP_POS_MSEC, start * 1000.0)
    frames = with_hand = hands_total = 0
    cpu = 0.0
    with mp.solutions.hands.Hands(static_image_mode=False, model_complexity=1, max_num_hands=2) as hands:
        while True:
            ok, bgr = cap.read()
            if not ok or cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0 >= end:
                break
            if size != (w, h):
                bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_LINEAR)
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            t = time.process_time()
            r = hands.process(rgb)
            cpu += time.process_time() - t
            n = len(r.multi_hand_landmarks or [])
            frames += 1
            with_hand += n > 0
            hands_total += n
    print(json.dumps({"frames": frames, "frames_with_hand": with_hand, "hands": hands_total,
                      "ms_per_frame": 1000.0 * cpu / max(frames, 1)}))


if __name__ == "__main__":
    main()
