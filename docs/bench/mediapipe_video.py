"""MediaPipe's own video mode on the job egohafl's `video` scope does, for `egohafl bench long --mediapipe`.

Decodes VIDEO with OpenCV, scales each frame to the annotation size (short side SHORT_SIDE, never up,
bilinear), and runs `mediapipe.solutions.hands` in video mode (static_image_mode=False,
model_complexity=1, max_num_hands=2, the default 0.5 thresholds) on every frame. Prints one JSON line:
frames, frames with a hand, hands, and the landmarks (pixels of the scaled frame) of every hand on the
frames listed in FRAMES_JSON (a JSON list of frame indices, counted from 0 in decode order). The caller
pins it to one core (`taskset`) and takes the process's CPU time from the OS, so the figure covers the
whole job: start-up, decoding, scaling and tracking. Needs mediapipe==0.10.21 in its own virtual
environment (it pins protobuf and numpy below what the test tools need).
"""

import json
import sys

import cv2
import mediapipe as mp


def main():
    video, short_side = sys.argv[1], int(sys.argv[2])
    wanted = set(json.load(open(sys.argv[3]))) if len(sys.argv) > 3 else set()
    cap = cv2.VideoCapture(video)
    if not cap.isOpened():
        sys.exit(f"cannot open {video}")
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    scale = min(1.0, short_side / min(w, h))
    size = (round(w * scale), round(h * scale))
    frames = with_hand = hands_total = 0
    landmarks = {}
    with mp.solutions.hands.Hands(static_image_mode=False, model_complexity=1, max_num_hands=2) as hands:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            if size != (w, h):
                bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_LINEAR)
            r = hands.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            found = r.multi_hand_landmarks or []
            if frames in wanted:
                landmarks[frames] = [[[p.x * size[0], p.y * size[1]] for p in hl.landmark] for hl in found]
            frames += 1
            with_hand += len(found) > 0
            hands_total += len(found)
    print(json.dumps({"frames": frames, "frames_with_hand": with_hand, "hands": hands_total, "landmarks": landmarks}))


if __name__ == "__main__":
    main()
