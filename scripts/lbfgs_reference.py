"""Reference runs of torch.optim.LBFGS for the L-BFGS parity test
(crates/model/tests/lbfgs.rs). Writes every objective evaluation of one `step()` call on two
fixed objectives, in float32 and float64, as JSON. Run through scripts/lbfgs_reference.sh."""
import json
import math
import sys

import torch


def rosenbrock(x):
    """The 8-dimensional Rosenbrock function."""
    return (100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2).sum()


A = [[math.cos(0.37 * (i + 1) * (j + 2) ** 1.3) for j in range(8)] for i in range(6)]
B = [math.cos(i) for i in range(6)]
MASK = [1.0, 0.0, 1.0, 1.0, 0.0, 1.0]


def masked_quadratic(x):
    """Masked mean of (A x - b)^2 over the entries where MASK is 1."""
    a = torch.tensor(A, dtype=x.dtype)
    b = torch.tensor(B, dtype=x.dtype)
    m = torch.tensor(MASK, dtype=x.dtype)
    r = a @ x - b
    return (m * r * r).sum() / m.sum()


PROBLEMS = {
    "rosenbrock": (rosenbrock, [-1.2, 1.0, -0.5, 0.8, 1.5, -0.3, 0.2, 0.9], 20),
    "masked_quadratic": (masked_quadratic, [0.5, -0.25, 0.0, 1.0, -1.0, 0.3, 0.7, -0.6], 12),
}
SETTINGS = {
    "lr": 1.0,
    "history_size": 10,
    "tolerance_grad": 1e-7,
    "tolerance_change": 1e-9,
    "line_search_fn": "strong_wolfe",
}


def run(objective, start, iterations, dtype):
    x = torch.tensor(start, dtype=dtype, requires_grad=True)
    opt = torch.optim.LBFGS([x], max_iter=iterations, max_eval=10 * iterations, **SETTINGS)
    losses = []

    def closure():
        opt.zero_grad()
        loss = objective(x)
        loss.backward()
        losses.append(loss.item())
        return loss

    opt.step(closure)
    return {"losses": losses, "x": x.detach().tolist()}


def main(out):
    result = {
        "torch": torch.__version__,
        "settings": SETTINGS,
        "masked_quadratic": {"a": A, "b": B, "mask": MASK},
        "problems": {},
    }
    for name, (objective, start, iterations) in PROBLEMS.items():
        result["problems"][name] = {
            "start": start,
            "max_iter": iterations,
            "max_eval": 10 * iterations,
            "float32": run(objective, start, iterations, torch.float32),
            "float64": run(objective, start, iterations, torch.float64),
        }
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
