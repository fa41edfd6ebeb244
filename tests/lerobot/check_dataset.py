"""Reads an exported LeRobot v3 dataset back as LeRobot does (pyarrow/pandas for the tables,
PyAV for the videos) and checks what lerobot-doctor does not: episode index ranges, frame
counts per episode in every video, timestamps 1/fps apart, tasks looked up by name; and that
every action and state row is one of the recording's own commands and arm states, in time
order (read with the Python mcap reader, independently of the exporter).

Usage: check_dataset.py DATASET REC.mcap [REC.mcap ...]   (one recording per episode)
       check_dataset.py --episodes-of-one DATASET REC.mcap  (every episode from one recording)
Prints one JSON line; exits 1 with the reasons when a check fails.
"""
import json
import sys
from pathlib import Path

import av
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from mcap.reader import make_reader

args = sys.argv[1:]
of_one = args[0] == "--episodes-of-one"
if of_one:
    args = args[1:]
root = Path(args[0])
recordings = args[1:]
problems = []


def check(ok, what):
    if not ok:
        problems.append(what)


info = json.loads((root / "meta/info.json").read_text())
fps = info["fps"]
data = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pandas()
episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pandas()
tasks = pd.read_parquet(root / "meta/tasks.parquet")
stats = json.loads((root / "meta/stats.json").read_text())

check(info["codebase_version"] == "v3.0", "codebase_version")
check(info["total_frames"] == len(data), f"total_frames {info['total_frames']} != {len(data)} rows")
check(info["total_episodes"] == len(episodes) and (of_one or len(episodes) == len(recordings)), "total_episodes")
check(list(data["index"]) == list(range(len(data))), "the global index is not 0..N-1")
for name in tasks.index:
    check(int(tasks.loc[name]["task_index"]) in set(data["task_index"]), f"task {name!r} unused")

video_keys = [k for k, f in info["features"].items() if f["dtype"] == "video"]
frames_per_video = {}
for key in video_keys:
    path = root / info["video_path"].format(video_key=key, chunk_index=0, file_index=0)
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        n = sum(1 for _ in c.decode(stream))
        check(stream.codec_context.name == "h264", f"{key}: codec {stream.codec_context.name}")
        shape = info["features"][key]["shape"]
        check([stream.height, stream.width] == shape[:2], f"{key}: {stream.width}x{stream.height} vs {shape}")
    frames_per_video[key] = n
    check(n == len(data), f"{key}: {n} video frames for {len(data)} rows")

for _, ep in episodes.iterrows():
    e = int(ep["episode_index"])
    rows = data[data["episode_index"] == e]
    lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    check(len(rows) == int(ep["length"]) == hi - lo, f"episode {e}: length/index range")
    check(list(rows["index"]) == list(range(lo, hi)), f"episode {e}: rows are not its index range")
    ts = rows["timestamp"].to_numpy(dtype=np.float64)
    check(np.allclose(np.diff(ts), 1.0 / fps, atol=1e-4) and abs(ts[0]) < 1e-6, f"episode {e}: timestamps not 1/fps apart")
    check(list(rows["frame_index"]) == list(range(len(rows))), f"episode {e}: frame_index")
    for key in video_keys:
        span = (ep[f"videos/{key}/to_timestamp"] - ep[f"videos/{key}/from_timestamp"]) * fps
        check(round(span) == len(rows), f"episode {e}: {key} covers {span:.1f} frames for {len(rows)} rows")

for key in ["observation.state", "action"] + video_keys:
    check(key in stats and {"min", "max", "mean", "std", "count"} <= set(stats[key]), f"stats of {key}")


def messages_of(path):
    """(topic, data) of every message in log-time order; a recording a killed recorder left
    (no summary, cut inside a chunk) is read as far as it goes, as a stream."""
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message
    channels, out = {}, []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    out.append((record.log_time, len(out), channels[record.channel_id], record.data))
        except Exception:
            # only a file without its closing magic may end in a cut
            f.seek(-8, 2)
            if not out or f.read(8) == b"\x89MCAP0\r\n":
                raise
    out.sort()
    return [(topic, data) for _, _, topic, data in out]


def recorded(path):
    """The recording's commands and arm states (arm 0) and right-hand grip apertures, in
    log-time order."""
    actions, states, apertures = [], [], []
    for topic, data in messages_of(path):
            if topic == "/teleop/state":
                a = json.loads(data)["arms"][0]
                actions.append(a["target_pos_m"] + a["target_quat_wxyz"] + [a["gripper"]])
            elif topic == "/robot/state":
                a = json.loads(data)["arms"][0]
                states.append(a["joints_rad"] + a["ee_pos_m"] + a["ee_quat_wxyz"] + [a["gripper"]])
            elif topic == "/hand/right":
                h = json.loads(data)
                if h["present"]:
                    k = np.array(h["keypoints_px"], dtype=np.float64)
                    # thumb tip to index tip, in hand sizes (wrist to middle-finger base)
                    apertures.append([np.linalg.norm(k[4] - k[8]) / np.linalg.norm(k[0] - k[9])])
    f32 = lambda v: np.array(v, dtype=np.float32)
    return f32(actions), f32(states), f32(apertures)


def in_order(rows, messages, quat, atol=1e-6):
    """Every row equals one message (a quaternion may have the other sign), never an earlier one."""
    last = 0
    for r in rows:
        flipped = r.copy()
        flipped[quat] = -flipped[quat]
        hits = np.flatnonzero(
            np.all(np.isclose(messages[last:], r, atol=atol), axis=1)
            | np.all(np.isclose(messages[last:], flipped, atol=atol), axis=1)
        )
        if len(hits) == 0:
            return False
        last += int(hits[0])
    return True


matched = {"action": 0, "state": 0}
for e in range(len(episodes)):
    rec = recordings[0] if of_one else recordings[e]
    actions, states, apertures = recorded(rec)
    rows = data[data["episode_index"] == e]
    act = np.stack(rows["action"].to_numpy()).astype(np.float32)
    st = np.stack(rows["observation.state"].to_numpy()).astype(np.float32)
    nj = st.shape[1] - 8
    # the commanded target and the gripper command the arm got
    cmd = np.concatenate([act[:, :7], rows[["teleop.gripper_command"]].to_numpy(dtype=np.float32)], axis=1)
    check(in_order(cmd, actions, slice(3, 7)), f"episode {e}: a command is no recorded command, or out of order")
    # the operator's grip aperture, from the recorded right hand
    check(in_order(act[:, 7:8], apertures, slice(0, 0), atol=1e-5), f"episode {e}: an aperture is no recorded hand's")
    check(in_order(st, states, slice(nj + 3, nj + 7)), f"episode {e}: a state is no recorded arm state, or out of order")
    matched["action"] += len(act)
    matched["state"] += len(st)
    check(len(np.unique(act, axis=0)) > 10, f"episode {e}: the action hardly changes")

print(json.dumps({
    "rows": len(data), "episodes": len(episodes), "fps": fps, "videos": frames_per_video,
    "matched": matched, "problems": problems,
    "tasks": [t for t, _ in sorted(((name, int(r["task_index"])) for name, r in tasks.iterrows()), key=lambda x: x[1])],
}))
sys.exit(1 if problems else 0)
