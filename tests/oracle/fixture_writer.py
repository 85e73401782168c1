"""The PyTorch oracles' fixture file (read by core/nn/oracle_fixture.h and core/nn/oracle_test.cc).

One record per tensor, values in full precision (repr of a float64):
    tensor <name> <rows> <cols>
    <rows*cols values, row-major>
A scalar is [1, 1], a vector [1, n], and a tensor of more dimensions [first, product of the rest].
The file is written whole under a temporary name and renamed, so a test never reads half of one.

Example:
    fixture = FixtureWriter()
    fixture.put("x", torch.randn(3, 4))
    fixture.write(args.out)
"""
import os


class FixtureWriter:
    def __init__(self):
        self.records = []

    def put(self, name, t):
        t = t.detach().double()
        if t.dim() == 0:
            t = t.reshape(1, 1)
        elif t.dim() == 1:
            t = t.reshape(1, -1)
        else:
            t = t.reshape(t.shape[0], -1)
        values = " ".join(repr(float(v)) for v in t.flatten().tolist())
        self.records.append(f"tensor {name} {t.shape[0]} {t.shape[1]}\n{values}\n")

    def write(self, path):
        # The fixture may run before anything else has made the build's oracle folder.
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            f.writelines(self.records)
        os.replace(tmp, path)
