"""Layer lists (see :mod:`nrp_core.learn.model`) of the two networks: Huang et al.'s GCNN and a diffusion net."""

from __future__ import annotations

from nrp_core.errors import NRPInputError


def seed_gcnn(
    n_inputs: int,
    n_reference: int,
    *,
    n_rho: int = 5,
    n_theta: int = 16,
    dropout: float = 0.5,
    widths: tuple[int, ...] = (64, 64, 128, 256, 1024, 512),
) -> list[dict]:
    """The GCNN of Huang et al. (shape correspondence for mass customisation): FC64 + IC64 + IC128 + IC256 + FC1024 + FC512 + softmax (bn, ReLU; dropout on the last FCs)."""
    if len(widths) != 6:
        raise NRPInputError(
            f"seed_gcnn needs 6 widths (FC, IC, IC, IC, FC, FC), got {len(widths)}. Fix: e.g. (64, 64, 128, 256, 1024, 512)."
        )
    fc0, ic1, ic2, ic3, fc4, fc5 = widths
    L = [{"type": "fc", "in": n_inputs, "out": fc0, "bn": True, "relu": True, "dropout": 0.0}]
    c = fc0
    for w in (ic1, ic2, ic3):
        L.append(
            {
                "type": "ic",
                "in": c,
                "out": w,
                "n_rho": n_rho,
                "n_theta": n_theta,
                "bn": True,
                "relu": True,
                "dropout": 0.0,
            }
        )
        c = w
    for w in (fc4, fc5):
        L.append({"type": "fc", "in": c, "out": w, "bn": True, "relu": True, "dropout": dropout})
        c = w
    L.append({"type": "classifier", "in": c, "out": n_reference})
    return L


def diffusion_net(
    n_inputs: int, n_reference: int, *, width: int = 128, n_blocks: int = 4, head: int = 256, dropout: float = 0.2
) -> list[dict]:
    """FC(width) + ``n_blocks`` spectral-diffusion blocks + FC(head) + softmax: discretisation-robust alternative."""
    L = [{"type": "fc", "in": n_inputs, "out": width, "bn": True, "relu": True, "dropout": 0.0}]
    L += [{"type": "diffusion", "width": width, "dropout": dropout} for _ in range(n_blocks)]
    L.append({"type": "fc", "in": width, "out": head, "bn": True, "relu": True, "dropout": dropout})
    L.append({"type": "classifier", "in": head, "out": n_reference})
    return L


ARCHITECTURES = {"gcnn": seed_gcnn, "diffusion": diffusion_net}
