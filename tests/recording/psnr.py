"""Decodes a recording's colour with an independent decoder (PyAV, FFmpeg's H.264 and MJPEG
decoders) and compares it with the raw frames of the recording it was made from.

Usage: psnr.py RAW.mcap CODED.mcap [TOPIC]   (TOPIC: /camera/color)
Prints JSON: frames in each, frames compared, PSNR mean/min (dB, over RGB), the codec.
The frames are matched by log time (every coded frame must have its raw frame).
"""
import json
import sys

import av
import numpy as np
from mcap.reader import make_reader


def messages(path, topic):
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic], log_time_order=False):
            yield schema.name, message.log_time, message.data


def field(data, number):
    """The bytes of length-delimited protobuf field `number` (what foxglove's image messages
    hold their data and format in), read without generated classes."""
    i, out = 0, {}
    while i < len(data):
        key, i = varint(data, i)
        f, wire = key >> 3, key & 7
        if wire == 0:
            _, i = varint(data, i)
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            n, i = varint(data, i)
            out[f] = data[i:i + n]
            i += n
        else:
            raise ValueError(f"wire type {wire}")
    return out.get(number)


def varint(data, i):
    shift = value = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def raw_frames(path, topic):
    out = {}
    for name, t, data in messages(path, topic):
        if name != "foxglove.RawImage":
            raise SystemExit(f"{path}: {topic} is {name}, not raw")
        # RawImage: width 2, height 3, encoding 4, step 5, data 6
        w, h = decode_uint(data, 2), decode_uint(data, 3)
        out[t] = np.frombuffer(field(data, 6), dtype=np.uint8).reshape(h, w, 3)
    return out


def decode_uint(data, number):
    """An unsigned field (varint or fixed32, as foxglove's widths are)."""
    i = 0
    while i < len(data):
        key, i = varint(data, i)
        f, wire = key >> 3, key & 7
        if wire == 0:
            v, i = varint(data, i)
            if f == number:
                return v
        elif wire == 2:
            n, i = varint(data, i)
            i += n
        elif wire == 1:
            i += 8
        elif wire == 5:
            if f == number:
                return int.from_bytes(data[i:i + 4], "little")
            i += 4
    raise ValueError(f"no field {number}")


def main():
    raw_path, coded_path = sys.argv[1], sys.argv[2]
    topic = sys.argv[3] if len(sys.argv) > 3 else "/camera/color"
    raw = raw_frames(raw_path, topic)
    coded = list(messages(coded_path, topic))
    schema = coded[0][0] if coded else ""
    # CompressedVideo: data 3, format 4; CompressedImage: data 2, format 3
    data_field, format_field = (3, 4) if schema == "foxglove.CompressedVideo" else (2, 3)
    fmt = field(coded[0][2], format_field).decode() if coded else ""
    codec = {"h264": "h264", "jpeg": "mjpeg"}.get(fmt)
    if codec is None:
        raise SystemExit(f"{coded_path}: {topic} is {schema} {fmt!r}")
    ctx = av.CodecContext.create(codec, "r")
    psnrs, missing, undecoded = [], 0, 0
    for _, t, data in coded:
        frames = ctx.decode(av.Packet(field(data, data_field)))
        if not frames:
            undecoded += 1
            continue
        img = frames[-1].to_ndarray(format="rgb24")
        ref = raw.get(t)
        if ref is None:
            missing += 1
            continue
        mse = np.mean((img.astype(np.float64) - ref.astype(np.float64)) ** 2)
        psnrs.append(99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse))
    print(json.dumps({
        "codec": codec, "raw_frames": len(raw), "coded_frames": len(coded), "compared": len(psnrs),
        "undecoded": undecoded, "without_raw": missing,
        "psnr_mean_db": float(np.mean(psnrs)) if psnrs else None,
        "psnr_min_db": float(np.min(psnrs)) if psnrs else None,
    }))


main()
