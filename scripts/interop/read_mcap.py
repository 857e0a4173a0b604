"""Reads a spirit MCAP recording with the official Python reader, decoding every message from
the schemas embedded in the file (no spirit code): `pip install mcap mcap-protobuf-support`, then
    python3 scripts/interop/read_mcap.py FILE.mcap
"""
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    s = reader.get_summary()
    print("profile:", reader.get_header().profile, "| schemas:", sorted(x.name for x in s.schemas.values()), "| messages:", s.statistics.message_count)
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        print(f"{message.log_time} {channel.topic} {schema.name} frame_id={decoded.frame_id!r}")
