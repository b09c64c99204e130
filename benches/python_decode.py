"""The Python baseline of the pipeline harness (benches/pipeline.rs): what a
user would script with the Python readers, decode only. Every message of the
given topics of an MCAP recording is read with the `mcap` package and decoded
with `mcap-protobuf-support`; nothing is done with them.

    python benches/python_decode.py RECORDING TOPIC...

Prints the number of messages decoded and the seconds it took.
"""

import sys
import time

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main() -> None:
    path, topics = sys.argv[1], sys.argv[2:]
    started = time.perf_counter()
    count = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, _decoded in reader.iter_decoded_messages(
            topics=topics
        ):
            count += 1
    print(count, time.perf_counter() - started)


if __name__ == "__main__":
    main()
