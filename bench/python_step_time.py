#!/usr/bin/env python3
"""PyTorch baseline for BM_PaperNetsStep: one step of the six nets at the paper's widths.

    /usr/bin/python3 bench/python_step_time.py [--steps 50]

Same nets as bench_nn (spec 3.3: rnn2 512 72->69 with init_net, rnn3 512 141->3, rnn4 1280 171->69,
rnn6 1024 240->3, rnn7 512 141->144, rnn8 512 141->2; random weights), eval mode, no_grad, batch 1,
one thread, state carried between steps as the estimator does. Prints the median time per step
(thread CPU time, comparable to bench_nn's CPU column, and wall time).
"""
import argparse
import statistics
import time

import torch

NETS = [  # name, input, hidden, output, has init_net
    ("rnn2", 72, 512, 69, True),
    ("rnn3", 141, 512, 3, False),
    ("rnn4", 171, 1280, 69, False),
    ("rnn6", 240, 1024, 3, False),
    ("rnn7", 141, 512, 144, False),
    ("rnn8", 141, 512, 2, False),
]


class Block(torch.nn.Module):
    def __init__(self, n_in, hidden, n_out, init):
        super().__init__()
        self.linear1 = torch.nn.Linear(n_in, hidden)
        self.rnn = torch.nn.LSTM(hidden, hidden, 2)
        self.linear2 = torch.nn.Linear(hidden, n_out)
        if init:
            self.init_net = torch.nn.Sequential(
                torch.nn.Linear(69, 512), torch.nn.ReLU(), torch.nn.Linear(512, 1024), torch.nn.ReLU(),
                torch.nn.Linear(1024, 2 * 2 * hidden))

    def forward(self, x, state):
        y = torch.relu(self.linear1(x)).view(1, 1, -1)
        y, state = self.rnn(y, state)
        return self.linear2(y.view(-1)), state


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50, help="timed steps (after 5 warm-up steps)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    nets = [(Block(i, h, o, init).eval(), i, h) for _, i, h, o, init in NETS]
    params = sum(p.numel() for net, _, _ in nets for p in net.parameters())
    inputs = [torch.randn(i) for _, i, _ in nets]
    states = [(torch.zeros(2, 1, h), torch.zeros(2, 1, h)) for _, _, h in nets]
    times, cpu_times = [], []
    with torch.no_grad():
        for t in range(args.steps + 5):
            t0, c0 = time.perf_counter(), time.thread_time()
            for k, (net, _, _) in enumerate(nets):
                _, states[k] = net(inputs[k], states[k])
            t1, c1 = time.perf_counter(), time.thread_time()
            if t >= 5:
                times.append(t1 - t0)
                cpu_times.append(c1 - c0)
    print(f"torch {torch.__version__}, 1 thread, {params / 1e6:.3f} M parameters")
    # Thread CPU time is the figure comparable to bench_nn's CPU column on a shared machine.
    print(f"six-net step over {len(times)} steps: median {statistics.median(cpu_times) * 1e3:.2f} ms thread CPU, "
          f"median {statistics.median(times) * 1e3:.2f} ms wall (min {min(times) * 1e3:.2f} ms)")


if __name__ == "__main__":
    main()
