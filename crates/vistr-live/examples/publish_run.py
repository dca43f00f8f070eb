#!/usr/bin/env python3
"""Replays one run of a vistr dataset to `vistr watch` over MQTT, as a camera and a
controller would publish it (docs/live.md has the protocol).

For each row of the run's encoder.csv it publishes the reading on
<prefix>/<cell>/encoder, then the frame's mask on <prefix>/<cell>/mask, both at
QoS 1, waiting for the broker to acknowledge each.

    pip install 'paho-mqtt>=2,<3'
    python3 publish_run.py cell/runs/nominal-r1 --cell press-3 --port 1883 --fps 30

Only the standard library and paho-mqtt: a template for a real camera or
controller bridge.
"""

import argparse
import csv
import pathlib
import struct
import sys
import time

import paho.mqtt.client as mqtt


def reading_payload(time_s, angles):
    """The time, then one angle per joint: little-endian IEEE 754 doubles."""
    return struct.pack(f"<{1 + len(angles)}d", time_s, *angles)


def mask_payload(frame, time_s, png):
    """The frame number (u64) and capture time (f64), little-endian, then the PNG file."""
    return struct.pack("<Qd", frame, time_s) + png


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path, help="a run folder: masks/ and encoder.csv")
    parser.add_argument("--cell", required=True, help="the cell's id in vistr watch")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=1883)
    parser.add_argument("--prefix", default="vistr", help="the topics' first levels")
    parser.add_argument("--fps", type=float, default=0.0, help="frames per second (0: as fast as acknowledged)")
    args = parser.parse_args()

    masks = {int(p.stem): p for p in (args.run_dir / "masks").glob("*.png")}
    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"publisher-{args.cell}")
    if client.connect(args.host, args.port) != mqtt.MQTT_ERR_SUCCESS:
        sys.exit(f"cannot connect to {args.host}:{args.port}")
    client.loop_start()
    frames = 0
    with open(args.run_dir / "encoder.csv", newline="") as encoder:
        rows = csv.reader(encoder)
        next(rows)  # frame,time_s,<joints>
        started = time.monotonic()
        for row in rows:
            frame, time_s = int(row[0]), float(row[1])
            angles = [float(value) for value in row[2:]]
            client.publish(f"{args.prefix}/{args.cell}/encoder", reading_payload(time_s, angles), qos=1).wait_for_publish()
            png = masks[frame].read_bytes()
            client.publish(f"{args.prefix}/{args.cell}/mask", mask_payload(frame, time_s, png), qos=1).wait_for_publish()
            frames += 1
            if args.fps > 0:
                time.sleep(max(0.0, started + frames / args.fps - time.monotonic()))
    client.loop_stop()
    client.disconnect()
    print(f"published {frames} frames of {args.run_dir.name} as cell {args.cell}")


if __name__ == "__main__":
    main()
