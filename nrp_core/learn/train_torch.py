"""Training with torch (the only module that imports it, lazily): ``pip install 'nrp[train]'``.

The torch network mirrors :func:`nrp_core.learn.model.forward_numpy` layer for layer, so
:func:`export` gives a :class:`~nrp_core.learn.model.LearnedModel` whose numpy forward
pass equals torch's eval-mode forward (to ~1e-5, tested).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.learn.model import BN_EPS, FORMAT, VERSION, LearnedModel, bn_mode, expected_shapes


def _torch():
    try:
        import torch
    except ImportError:
        raise NRPInputError(
            "training needs torch, which is not installed. Fix: pip install 'nrp[train]' "
            "(or pip install torch==2.13.0); prediction works without it."
        ) from None
    return torch


@dataclass
class Sample:
    """One training shape: ``feats`` (shape_features arrays), ``labels`` (n,) int64 internal order (-1 ignored), ``patch``."""

    feats: dict
    labels: np.ndarray
    patch: object = None


def build_network(layers: list[dict]):
    """A ``torch.nn.Module`` for ``layers``; call it with ``(x, evals, evecs, mass, patch, rows=None)``."""
    torch = _torch()
    nn = torch.nn

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.cfg = layers
            self.mods = nn.ModuleList()
            for L in layers:
                m = nn.Module()
                t = L["type"]
                if t in ("fc", "classifier"):
                    m.lin = nn.Linear(L["in"], L["out"])
                elif t == "ic":
                    R, T = L["n_rho"], L["n_theta"]
                    m.W = nn.Parameter(torch.randn(R, T, L["in"], L["out"]) * np.sqrt(2.0 / (R * T * L["in"])))
                    m.b = nn.Parameter(torch.zeros(L["out"]))
                    idx = (torch.arange(T)[None, :] + torch.arange(T)[:, None]) % T
                    m.register_buffer("rot", idx, persistent=False)
                else:
                    c = L["width"]
                    m.t = nn.Parameter(torch.full((c,), 0.0).uniform_(1e-3, 5e-2))
                    m.lin1 = nn.Linear(2 * c, c)
                    m.lin2 = nn.Linear(c, c)
                if t in ("fc", "ic") and L.get("bn"):
                    m.bn = nn.BatchNorm1d(L["out"], eps=BN_EPS, track_running_stats=bn_mode(L) == "running")
                m.drop = nn.Dropout(float(L.get("dropout", 0.0)))
                self.mods.append(m)

        def forward(self, x, evals, evecs, mass, patch=None, rows=None):
            n = x.shape[0]
            for L, m in zip(self.cfg, self.mods):
                t = L["type"]
                if t == "classifier":
                    if rows is not None:
                        x = x[rows]
                    x = m.lin(m.drop(x))
                    continue
                if t == "fc":
                    x = m.lin(m.drop(x))
                elif t == "ic":
                    R, T = L["n_rho"], L["n_theta"]
                    X = torch.sparse.mm(patch, m.drop(x)).reshape(n, R * T * x.shape[1])
                    Ws = m.W[:, m.rot].permute(0, 2, 3, 1, 4).reshape(R * T * L["in"], T * L["out"])
                    x = (X @ Ws).reshape(n, T, L["out"]).amax(dim=1) + m.b
                else:
                    coef = evecs.T @ (mass[:, None] * x)
                    coef = coef * torch.exp(-evals[:, None] * m.t.abs()[None, :])
                    d = evecs @ coef
                    h = torch.relu(m.lin1(torch.cat([x, d], dim=1)))
                    x = x + m.lin2(m.drop(h))
                if t in ("fc", "ic"):
                    if L.get("bn"):
                        x = m.bn(x)
                    if L.get("relu", True):
                        x = torch.relu(x)
            return x

    return Net()


def export(net, config: dict) -> LearnedModel:
    """The numpy :class:`LearnedModel` of a trained network (``config`` holds everything but the arrays)."""
    params = {}
    for i, (L, m) in enumerate(zip(net.cfg, net.mods)):
        t = L["type"]
        g = lambda a: a.detach().cpu().numpy().astype(np.float32)  # noqa: E731
        if t in ("fc", "classifier"):
            params[f"{i}.W"], params[f"{i}.b"] = g(m.lin.weight).T.copy(), g(m.lin.bias)
        elif t == "ic":
            params[f"{i}.W"], params[f"{i}.b"] = g(m.W), g(m.b)
        else:
            params[f"{i}.t"] = g(m.t)
            params[f"{i}.W1"], params[f"{i}.b1"] = g(m.lin1.weight).T.copy(), g(m.lin1.bias)
            params[f"{i}.W2"], params[f"{i}.b2"] = g(m.lin2.weight).T.copy(), g(m.lin2.bias)
        if t in ("fc", "ic") and L.get("bn"):
            params[f"{i}.bn_gamma"], params[f"{i}.bn_beta"] = g(m.bn.weight), g(m.bn.bias)
            if bn_mode(L) == "running":
                params[f"{i}.bn_mean"], params[f"{i}.bn_var"] = g(m.bn.running_mean), g(m.bn.running_var)
    model = LearnedModel(config, params)
    expected_shapes(config["layers"])
    model.validate("trained model")
    return model


def sparse_tensor(P):
    """A scipy sparse matrix as a torch sparse COO float32 tensor."""
    torch = _torch()
    P = P.tocoo()
    idx = torch.from_numpy(np.vstack([P.row, P.col]).astype(np.int64))
    # indices come from a valid scipy matrix: say so, which also silences torch's invariant-check warning
    return torch.sparse_coo_tensor(
        idx, torch.from_numpy(P.data.astype(np.float32)), P.shape, check_invariants=False
    ).coalesce()


def tensors(sample: Sample, dtype=np.float32):
    torch = _torch()
    f = sample.feats
    out = [torch.from_numpy(np.ascontiguousarray(f[k], dtype=dtype)) for k in ("x", "evals", "evecs", "mass")]
    P = sparse_tensor(sample.patch) if sample.patch is not None else None
    out.append(P.to(torch.float64) if P is not None and dtype == np.float64 else P)
    return out


def train(
    samples: list[Sample],
    config: dict,
    *,
    epochs: int = 10,
    lr: float = 1e-3,
    n_rows: int = 2000,
    seed: int = 0,
    threads: int = 1,
    time_limit_s: float | None = None,
    log: Callable[[str], None] | None = None,
    init: LearnedModel | None = None,
    lr_schedule: str = "constant",
) -> tuple[LearnedModel, dict]:
    """Train ``config['layers']`` with Adam + cross-entropy, one shape per step, ``n_rows`` labelled vertices per step.

    ``init``: start from this model's weights (same layers) instead of a random initialisation.
    ``lr_schedule``: ``"constant"`` or ``"cosine"`` (per step from ``lr`` down to ``lr / 50`` over ``epochs``).
    Float32 subnormals are flushed to zero while training (``exp(-lambda t)`` of the diffusion
    layers underflows into them once ``t`` has grown, and each product touching them is several
    times slower); the
    default (off) is restored afterwards.
    Returns the exported model and a training record (epochs run, seconds, losses, threads).
    """
    torch = _torch()
    if lr_schedule not in ("constant", "cosine"):
        raise NRPInputError(f"unknown learning-rate schedule '{lr_schedule}'. Fix: 'constant' or 'cosine'.")
    torch.set_flush_denormal(True)
    try:
        return _train(
            torch,
            samples,
            config,
            epochs=epochs,
            lr=lr,
            n_rows=n_rows,
            seed=seed,
            threads=threads,
            time_limit_s=time_limit_s,
            log=log,
            init=init,
            lr_schedule=lr_schedule,
        )
    finally:
        torch.set_flush_denormal(False)


def _train(torch, samples, config, *, epochs, lr, n_rows, seed, threads, time_limit_s, log, init, lr_schedule):
    torch.set_num_threads(int(threads))
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if not samples:
        raise NRPInputError("no training shapes. Fix: pass at least one mesh with labels.")
    if init is not None and init.layers != config["layers"]:
        raise NRPInputError(
            "the initial model's layers differ from the config's. Fix: fine-tune with the model's own config."
        )
    net = build_network(config["layers"]) if init is None else network_from_model(init)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = (
        torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs * len(samples)), eta_min=lr / 50)
        if lr_schedule == "cosine"
        else None
    )
    data = [tensors(s) for s in samples]
    labelled = [np.flatnonzero(s.labels >= 0) for s in samples]
    labels = [torch.from_numpy(s.labels.astype(np.int64)) for s in samples]
    t0 = time.perf_counter()
    losses, ep, stopped = [], 0, False
    for ep in range(1, epochs + 1):
        net.train()
        tot, cnt = 0.0, 0
        for j in rng.permutation(len(samples)):
            lab = labelled[j]
            rows = lab if lab.size <= n_rows else rng.choice(lab, n_rows, replace=False)
            rows_t = torch.from_numpy(np.sort(rows))
            x, ev, evec, mass, P = data[j]
            logits = net(x, ev, evec, mass, P, rows=rows_t)
            loss = torch.nn.functional.cross_entropy(logits, labels[j][rows_t])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            tot += float(loss.detach())
            cnt += 1
            if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
                stopped = True  # a wall-clock cap: stop at the step that passes it, mid-epoch
                break
        losses.append(tot / max(cnt, 1))
        if log:
            log(
                f"epoch {ep}: loss {losses[-1]:.4f}, {time.perf_counter() - t0:.0f} s"
                + (f" (time limit: stopped after {cnt} of {len(samples)} shapes)" if stopped else "")
            )
        if stopped:
            break
    net.eval()
    rec = {
        "epochs": ep,
        "stopped_by_time_limit": stopped,
        "train_time_s": time.perf_counter() - t0,
        "loss": losses,
        "threads": int(threads),
        "lr": lr,
        "lr_schedule": lr_schedule,
        "lr_final": float(opt.param_groups[0]["lr"]),
        "n_rows": n_rows,
        "seed": seed,
        "torch": torch.__version__,
        "n_shapes": len(samples),
    }
    config = {**config, "format": FORMAT, "version": VERSION, "training": rec}
    return export(net, config), rec


def forward_torch(model_net, feats: dict, patch=None, dtype=np.float32) -> np.ndarray:
    """Eval-mode logits ``(n, n_reference)`` of a torch network in ``dtype`` (for the equality test)."""
    torch = _torch()
    x, ev, evec, mass, P = tensors(Sample(feats, np.zeros(0), patch), dtype)
    model_net.eval()
    net = model_net.double() if dtype == np.float64 else model_net
    with torch.no_grad():
        out = net(x, ev, evec, mass, P).numpy()
    if dtype == np.float64:
        model_net.float()
    return out


def network_from_model(model: LearnedModel):
    """The torch network of a :class:`LearnedModel` (weights copied in), e.g. to compare the two forward passes."""
    torch = _torch()
    net = build_network(model.layers)
    with torch.no_grad():
        for i, (L, m) in enumerate(zip(net.cfg, net.mods)):
            t = L["type"]
            P = lambda name, i=i: torch.from_numpy(np.ascontiguousarray(model.p(i, name)))  # noqa: E731
            if t in ("fc", "classifier"):
                m.lin.weight.copy_(P("W").T)
                m.lin.bias.copy_(P("b"))
            elif t == "ic":
                m.W.copy_(P("W"))
                m.b.copy_(P("b"))
            else:
                m.t.copy_(P("t"))
                m.lin1.weight.copy_(P("W1").T)
                m.lin1.bias.copy_(P("b1"))
                m.lin2.weight.copy_(P("W2").T)
                m.lin2.bias.copy_(P("b2"))
            if t in ("fc", "ic") and L.get("bn"):
                m.bn.weight.copy_(P("bn_gamma"))
                m.bn.bias.copy_(P("bn_beta"))
                if bn_mode(L) == "running":
                    m.bn.running_mean.copy_(P("bn_mean"))
                    m.bn.running_var.copy_(P("bn_var"))
    net.eval()
    return net
