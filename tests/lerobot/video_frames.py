"""Decodes every frame of a video with PyAV (FFmpeg's decoder, as LeRobot reads videos) and
prints one JSON line: frames, width, height, codec. Usage: video_frames.py VIDEO.mp4"""
import json
import sys

import av

with av.open(sys.argv[1]) as c:
    s = c.streams.video[0]
    n = sum(1 for _ in c.decode(s))
    print(json.dumps({"frames": n, "width": s.width, "height": s.height, "codec": s.codec_context.name}))
