#!/usr/bin/env python3
"""A Foxglove WebSocket client for the live view's test: it offers the Foxglove SDK's
subprotocol `foxglove.sdk.v1` and the older name `foxglove.websocket.v1` (the SDK's server
accepts the first only) and reports which the server chose.

usage: foxglove_client.py URL SECONDS TOPIC...

Connects (retrying until the server is up), reads the advertisements, subscribes to the
TOPICs, and for SECONDS counts the messageData frames per topic. Prints one JSON object:
  subprotocol the subprotocol the server chose
  server      the serverInfo name
  advertised  {topic: {schemaName, encoding}}
  counts      {topic: messages received}
  first       {topic: the first message's payload as JSON (json channels) or its size}
"""

import asyncio
import json
import struct
import sys
import time

import websockets


async def main(url, seconds, topics):
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(
                url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)
    out = {"subprotocol": None, "server": None, "advertised": {}, "counts": {}, "first": {}}
    channels, subs = {}, {}
    end = None
    async with ws:
        out["subprotocol"] = ws.subprotocol
        while end is None or time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    out["server"] = msg["name"]
                elif msg["op"] == "advertise":
                    new = []
                    for c in msg["channels"]:
                        channels[c["id"]] = c
                        out["advertised"][c["topic"]] = {
                            "schemaName": c["schemaName"],
                            "encoding": c["encoding"],
                        }
                        if c["topic"] in topics:
                            sid = len(subs) + 1
                            subs[sid] = c
                            new.append({"id": sid, "channelId": c["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                        if end is None:
                            end = time.monotonic() + seconds
            elif frame[0] == 0x01:  # messageData: op, subscription id, log time, payload
                sid, _t = struct.unpack_from("<IQ", frame, 1)
                c = subs[sid]
                topic = c["topic"]
                out["counts"][topic] = out["counts"].get(topic, 0) + 1
                payload = frame[13:]
                if topic not in out["first"]:
                    out["first"][topic] = (
                        json.loads(payload) if c["encoding"] == "json" else len(payload)
                    )
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], float(sys.argv[2]), sys.argv[3:]))
