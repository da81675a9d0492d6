"""Writes the tensors of a .safetensors file as a torch.save state dict (.pt), as the authors'
checkpoint is: an OrderedDict of float32 tensors saved by torch itself, so the benchmark reads the
file layout torch writes (stored zip entries, 64-byte aligned storages, protocol-2 pickle).

    write_torch_checkpoint.py IN.safetensors OUT.pt

Used by bench/bench_cold_start.cpp; needs numpy and torch (the interpreter CMake found).
"""
import collections
import json
import struct
import sys

import numpy as np
import torch

DTYPES = {"F32": np.float32, "F16": np.float16, "F64": np.float64}


def main(source, target):
    with open(source, "rb") as f:
        blob = f.read()
    (header_len,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + header_len])
    data = memoryview(blob)[8 + header_len :]
    state = collections.OrderedDict()
    for name in sorted(k for k in header if k != "__metadata__"):
        entry = header[name]
        begin, end = entry["data_offsets"]
        array = np.frombuffer(data[begin:end], dtype=DTYPES[entry["dtype"]]).reshape(entry["shape"])
        state[name] = torch.from_numpy(array.copy())
    torch.save(state, target)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: write_torch_checkpoint.py IN.safetensors OUT.pt")
    main(sys.argv[1], sys.argv[2])
