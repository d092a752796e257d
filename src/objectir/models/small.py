"""``ObjectIRSmall``: the small mesh network objectir ships (``Retargeter.from_pretrained()``).

A variant of :class:`objectir.models.ObjectIRNet` small enough to train on a CPU and to run
in a few milliseconds. Instead of ResNet-50 features of the pixels it reads channels
rasterised from the object boxes (:func:`objectir.models.box_channels`), two coordinate
channels and the condition planes (input aspect, target height and width ratios), optionally
the pixels too, at 64 x 64: six 3 x 3 convolutions with group normalisation (the first with
stride 2, max-pooling after the 2nd and 4th), a 1 x 1 reduction and a two-layer regressor
whose last layer is bilinear in the condition vector.

The regressor does not output vertex positions directly: it outputs, for every mesh edge, a
stiffness and a rest length (as corrections of a prior: the edge's object coverage pooled
along its grid line, and the paper's uniform object scale ``s``), and a closed-form layer
(:func:`spring_lengths`) stretches each grid row (column) of edges, as a chain of springs, to
span the output width (height) exactly; :func:`lengths_to_motion` turns the lengths into the
motion. So the output mesh always lies on the output rectangle and never folds along its grid
lines, and the ratio enters the geometry exactly rather than through learned weights.

Because it sees boxes rather than pixels it works with boxes from any detector (or a user),
and it covers any ratio: width, height or both axes, reduction and enlargement (the latter
directly as the paper's inverse deformation). See ``docs/training.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..mesh import Mesh  # noqa: F401  (doctest)
from .objectir_net import MeshNet

__all__ = [
    "ObjectIRSmall",
    "grid_edge_coverage",
    "invert_lines",
    "lengths_to_motion",
    "object_rest_lengths",
    "spring_lengths",
]


#: Rest-length priors of :class:`ObjectIRSmall` (see :func:`object_rest_lengths`).
PRIORS = ("paper", "axis")


class ObjectIRSmall(MeshNet):
    """The small mesh network (about 1.03 M parameters, 4.1 MB in float32).

    Convention:
        the model protocol of :class:`objectir.models.MeshNet` (``model(image, out_size,
        boxes, valid) -> (B, U+1, V+1, 2)`` output pixels relative to the rigid output mesh).

    Args:
        grid: ``(U, V)`` quads.
        input_size: ``(h, w)`` of the rasterised inputs (default 64 x 64).
        inputs: subset of ``("image", "boxes", "ratio")`` (default ``("boxes", "ratio")``).
        widths: channels of the three stages (two convolutions each).
        hidden: width of the regressor's hidden layer.
        passes: rescaling passes of the spring layer (objects squeezed along one axis are
            rescaled along both, see :meth:`predict`); only with ``prior="paper"``.
        prior: the rest length of object edges the corrections start from
            (:func:`object_rest_lengths`): ``"paper"``, the paper's uniform scale
            ``s = sqrt(rh rw)`` (objects shrink along both axes); ``"axis"``, the axis-aligned
            objective of ``retarget()``'s default (objects keep their input size where they fit
            and are squeezed along the changed axis where they do not; an axis whose length
            does not change keeps every edge's length exactly, so rows keep their height in a
            width change).

    Example:
        >>> net = ObjectIRSmall()
        >>> boxes = torch.tensor([[[10.0, 20.0, 60.0, 90.0]]])
        >>> with torch.no_grad():
        ...     motion = net(torch.rand(1, 3, 112, 160), (112, 80), boxes)
        >>> m_f = Mesh.rigid(112, 80, (8, 8)).deform(motion)
        >>> right = round(float(m_f.vertices[0, :, -1, 0].max()), 3)  # on the rectangle
        >>> motion.shape, bool(m_f.folded().any()), right
        (torch.Size([1, 9, 9, 2]), False, 80.0)
    """

    arch = "objectir_small"
    coords: Tensor

    def __init__(
        self,
        grid: tuple[int, int] | int = (8, 8),
        *,
        input_size: tuple[int, int] = (64, 64),
        inputs: Sequence[str] = ("boxes", "ratio"),
        widths: Sequence[int] = (32, 64, 96),
        hidden: int = 256,
        passes: int = 3,
        enlargement: str = "inverse",
        prior: str = "paper",
    ) -> None:
        super().__init__(grid, input_size=input_size, inputs=inputs, enlargement=enlargement)
        if prior not in PRIORS:
            raise ValueError(f"prior must be one of {list(PRIORS)}, got {prior!r}")
        self.prior = prior
        if not ({"boxes", "image"} & set(self.inputs)):
            raise ValueError(f"ObjectIRSmall needs 'boxes' or 'image' among its inputs, got {inputs!r}")
        self.widths = tuple(int(c) for c in widths)
        if len(self.widths) != 3:
            raise ValueError(f"widths must give the channels of the 3 stages, got {widths!r}")
        self.hidden = int(hidden)
        self.passes = int(passes)
        cin = 3 * ("image" in self.inputs) + 2 * ("boxes" in self.inputs) + 2 + 3 * ("ratio" in self.inputs)
        w1, w2, w3 = self.widths

        def block(ci: int, co: int, stride: int = 1) -> list[nn.Module]:
            return [
                nn.Conv2d(ci, co, 3, stride=stride, padding=1),
                nn.GroupNorm(8, co),
                nn.ReLU(inplace=True),
            ]

        self.body = nn.Sequential(
            *block(cin, w1, 2),
            *block(w1, w1),
            nn.MaxPool2d(2, 2),
            *block(w1, w2),
            *block(w2, w2),
            nn.MaxPool2d(2, 2),
            *block(w2, w3),
            *block(w3, w3),
            nn.Conv2d(w3, 32, 1),
            nn.ReLU(inplace=True),
        )
        fh, fw = self.input_size[0] // 8, self.input_size[1] // 8
        if fh < 1 or fw < 1:
            raise ValueError(f"input_size must be at least 8 x 8, got {self.input_size}")
        self.feature_size = (fh, fw)
        ys = (torch.arange(self.input_size[0]) + 0.5) / self.input_size[0] * 2 - 1
        xs = (torch.arange(self.input_size[1]) + 0.5) / self.input_size[1] * 2 - 1
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        self.register_buffer("coords", torch.stack([gx, gy])[None], persistent=False)
        u, v = self.grid
        self.num_lengths = 2 * ((u + 1) * v + u * (v + 1))
        # the last layer is bilinear in the condition: out = sum_m c_m (W_m h + b_m), c = (1, cond)
        self.regressor = nn.Sequential(
            nn.Linear(32 * fh * fw + 3, self.hidden),
            nn.LayerNorm(self.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(self.hidden, 4 * self.num_lengths),
        )
        # log of the background stiffness relative to objects (the solver's background weight is 0.002)
        self.background = nn.Parameter(torch.tensor(math.log(0.002)))
        for mod in self.modules():  # He initialisation keeps the activations alive through the stack
            if isinstance(mod, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_normal_(mod.weight, nonlinearity="relu")
                if mod.bias is not None:
                    nn.init.zeros_(mod.bias)
        last = self.regressor[-1]
        assert isinstance(last, nn.Linear)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)

    def config(self) -> dict[str, Any]:
        cfg = super().config()
        cfg.update(widths=list(self.widths), hidden=self.hidden, passes=self.passes)
        if self.prior != "paper":  # weights files written before the option load unchanged
            cfg["prior"] = self.prior
        return cfg

    def predict(self, x: Tensor, boxes: Tensor, valid: Tensor, cond: Tensor) -> Tensor:
        b = boxes.shape[0]
        dt = self.coords.dtype
        chans: list[Tensor] = []
        if "image" in self.inputs:
            chans.append(x.to(dt))
        chans += self._extras(boxes, valid, cond, self.input_size, dt)
        chans.append(self.coords.expand(b, -1, -1, -1))
        f: Tensor = self.body(torch.cat(chans, 1)).flatten(1)
        c = torch.cat([torch.ones_like(cond[:, :1]), cond], 1).to(dt)  # (B, 4)
        raw: Tensor = self.regressor(torch.cat([f, cond.to(dt)], 1))
        out = (raw.view(b, 4, -1) * c[:, :, None]).sum(1)
        # without objects there is nothing to protect: no correction, the springs give plain scaling
        out = out * valid.any(1, keepdim=True).to(dt)
        u, v = self.grid
        nh, nv = (u + 1) * v, u * (v + 1)
        stiff_x, shift_x = out[:, :nh].view(b, u + 1, v), out[:, nh : 2 * nh].view(b, u + 1, v)
        stiff_y = out[:, 2 * nh : 2 * nh + nv].view(b, u, v + 1)
        shift_y = out[:, 2 * nh + nv :].view(b, u, v + 1)
        if "boxes" in self.inputs:
            cov_x, cov_y = grid_edge_coverage(boxes.to(dt), valid, self.grid)
        else:
            cov_x, cov_y = boxes.new_zeros(b, u + 1, v).to(dt), boxes.new_zeros(b, u, v + 1).to(dt)
        rest_x, rest_y = object_rest_lengths(cond.to(dt), self.prior)
        if self.prior == "axis":
            # an axis whose length does not change keeps every edge's length: no correction there
            shift_x = shift_x * (cond[:, 2].abs() > 1e-6).to(dt)[:, None, None]
            shift_y = shift_y * (cond[:, 1].abs() > 1e-6).to(dt)[:, None, None]
        # stiffness prior: the object coverage of each column (row) of edges, as the solver's
        # straight grid lines pool it, plus a small background stiffness; the net corrects it
        bg = self.background.exp()
        stiff_x = (cov_x.mean(1, keepdim=True) + bg).log() + stiff_x
        stiff_y = (cov_y.mean(2, keepdim=True) + bg).log() + stiff_y
        tx, ty = rest_x[:, None, None] * shift_x.exp(), rest_y[:, None, None] * shift_y.exp()
        kx, ky = stiff_x.clamp(-30, 30).exp(), stiff_y.clamp(-30, 30).exp()
        f = torch.ones_like(rest_x)[:, None, None]
        for _ in range(self.passes if self.prior == "paper" else 0):
            lx = spring_lengths(stiff_x, tx * f, float(v), -1)
            ly = spring_lengths(stiff_y, ty * f, float(u), -2)
            # where the objects could not keep their rest length along one axis (squeezed or
            # stretched, stiffness-weighted), rescale them along both by the same factor and
            # stretch again: the objects keep their aspect
            fx = (kx * lx).sum((1, 2)) / (kx * tx * f).sum((1, 2))
            fy = (ky * ly).sum((1, 2)) / (ky * ty * f).sum((1, 2))
            f = f * (fx * fy).clamp(0.2, 5.0)[:, None, None]
        lx = spring_lengths(stiff_x, tx * f, float(v), -1)
        ly = spring_lengths(stiff_y, ty * f, float(u), -2)
        motion = lengths_to_motion(lx, ly)
        # an enlargement is the paper's inverse deformation: the springs give the forward mesh
        # (input -> enlarged output), each grid line is inverted as a piecewise-linear map
        enlarge = (cond[:, 1] + cond[:, 2]) > 0
        return torch.where(enlarge[:, None, None, None], invert_lines(motion), motion)


def grid_edge_coverage(boxes: Tensor, valid: Tensor, grid: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """Fraction of each edge of the rigid ``grid`` mesh inside the union of the boxes (max over boxes).

    Convention:
        ``boxes`` ``(B, N, 4)`` in ``[0, 1]`` coordinates of the image; returns the horizontal
        edges ``(B, U+1, V)`` and the vertical edges ``(B, U, V+1)``, in [0, 1].

    Example:
        >>> box, ok = torch.tensor([[[0.0, 0.0, 0.5, 1.0]]]), torch.tensor([[True]])
        >>> cx, cy = grid_edge_coverage(box, ok, (2, 2))
        >>> cx[0].tolist(), cy[0].tolist()
        ([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]], [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    """
    u, v = grid
    b = boxes.shape[0]
    bx = torch.cat([boxes, boxes.new_zeros(b, 1, 4)], 1)
    ok = torch.cat([valid, valid.new_zeros(b, 1)], 1).to(boxes.dtype)[:, :, None, None]
    x1, y1, x2, y2 = (t[:, :, None, None] for t in bx.unbind(-1))
    xs = torch.arange(v + 1, device=boxes.device, dtype=boxes.dtype) / v
    ys = torch.arange(u + 1, device=boxes.device, dtype=boxes.dtype) / u

    def overlap(lo: Tensor, hi: Tensor, a: Tensor, c: Tensor, n: int) -> Tensor:
        return (torch.minimum(hi, c) - torch.maximum(lo, a)).clamp(min=0) * n

    # horizontal edge (i, j): y = ys[i], x in [xs[j], xs[j+1]]
    yh = ys[None, None, :, None]
    on_h = ((yh >= y1) & (yh <= y2)).to(boxes.dtype)
    cov_x = (on_h * overlap(x1, x2, xs[:-1][None, None, None, :], xs[1:][None, None, None, :], v) * ok).amax(
        1
    )
    xv = xs[None, None, None, :]
    on_v = ((xv >= x1) & (xv <= x2)).to(boxes.dtype)
    cov_y = (on_v * overlap(y1, y2, ys[:-1][None, None, :, None], ys[1:][None, None, :, None], u) * ok).amax(
        1
    )
    return cov_x, cov_y


def object_rest_lengths(cond: Tensor, prior: str = "paper") -> tuple[Tensor, Tensor]:
    """Rest lengths (output cells) of object edges along x and y, for the forward deformation.

    ``prior="paper"``: objects keep the paper's scale ``s = sqrt(rh rw)``, one uniform scale for
    both axes: an input edge of ``1 / rw`` output cells becomes ``s / rw`` (``s / rh``
    vertically). ``prior="axis"``: objects keep their input size, ``1 / rw`` and ``1 / rh``
    (the axis-aligned objective: nothing shrinks along an axis that does not change).

    Args:
        cond: ``(B, 3)`` ``(log(w / h), log(h' / h), log(w' / w))``.
        prior: ``"paper"`` or ``"axis"``.

    Returns:
        ``(rest_x, rest_y)``, each ``(B,)``.

    Example:
        >>> cond = torch.tensor([[0.0, 0.0, math.log(0.5)]])  # half the width
        >>> [round(float(t), 4) for t in object_rest_lengths(cond)]
        [1.4142, 0.7071]
        >>> [round(float(t), 4) for t in object_rest_lengths(cond, "axis")]
        [2.0, 1.0]
    """
    rh, rw = cond[:, 1].exp(), cond[:, 2].exp()
    if prior == "axis":
        return 1 / rw, 1 / rh
    if prior != "paper":
        raise ValueError(f"prior must be one of {list(PRIORS)}, got {prior!r}")
    s = (rh * rw).sqrt()
    return s / rw, s / rh


def spring_lengths(
    log_stiffness: Tensor, rest: Tensor, total: float, dim: int, min_length: float = 0.15
) -> Tensor:
    """Edge lengths along ``dim`` minimising ``sum k (l - rest)^2`` subject to ``sum l = total``.

    A chain of springs of stiffness ``k = exp(log_stiffness)`` and rest lengths ``rest``
    stretched to span ``total`` exactly: ``l = rest + lambda / k`` with one ``lambda`` per
    chain (closed form, differentiable). Lengths are kept above ``min_length`` (smoothly)
    and the chain is renormalised to ``total``.

    Example:
        >>> spring_lengths(torch.zeros(1, 4), torch.ones(1, 4), 2.0, -1).tolist()
        [[0.5, 0.5, 0.5, 0.5]]
    """
    k = log_stiffness.clamp(-30, 30).exp()
    inv = 1.0 / k
    lam = (total - rest.sum(dim, keepdim=True)) / inv.sum(dim, keepdim=True)
    raw = rest + lam * inv
    pos = min_length + F.softplus((raw - min_length) * 8.0) / 8.0
    return pos * (total / pos.sum(dim, keepdim=True))


def invert_lines(motion: Tensor) -> Tensor:
    """The inverse deformation, grid line by grid line (cell units).

    ``motion`` is a forward mesh: rigid input vertex ``(i, j)`` goes to ``(j, i) + motion``
    (output cells). Each grid row, read as a monotone piecewise-linear map of x, is inverted
    at the rigid output abscissas ``0..V`` (and each column at ``0..U``), which gives the
    source positions of the rigid output vertices, i.e. the ``M_f`` of an enlargement.

    Example:
        >>> m = torch.zeros(1, 3, 3, 2)
        >>> m[0, :, 1, 0] = 0.5  # the middle column moves right by half a cell
        >>> round(invert_lines(m)[0, 0, 1, 0].item(), 4)  # output x = 1 came from input x = 2 / 3
        -0.3333
    """
    b, r, c, _ = motion.shape
    u, v = r - 1, c - 1
    jx = torch.arange(v + 1, device=motion.device, dtype=motion.dtype)
    iy = torch.arange(u + 1, device=motion.device, dtype=motion.dtype)

    def inv(knots: Tensor, n: int, grid: Tensor) -> Tensor:  # knots (M, n+1) increasing -> (M, n+1)
        q = grid.expand(knots.shape[0], -1).contiguous()
        k = torch.searchsorted(knots.contiguous(), q, right=True).clamp(1, n) - 1
        x0, x1 = knots.gather(1, k), knots.gather(1, k + 1)
        return k.to(knots.dtype) + (q - x0) / (x1 - x0).clamp(min=1e-6)

    xs = (motion[..., 0] + jx).reshape(b * r, c)
    ys = (motion[..., 1] + iy[:, None]).transpose(1, 2).reshape(b * c, r)
    px = inv(xs, v, jx).reshape(b, r, c) - jx
    py = inv(ys, u, iy).reshape(b, c, r).transpose(1, 2) - iy[:, None]
    return torch.stack([px, py], -1)


def lengths_to_motion(lx: Tensor, ly: Tensor) -> Tensor:
    """Mesh motion (cell units) from edge lengths: each grid row and column is a cumulative sum.

    ``lx`` ``(B, U+1, V)``: the lengths of the horizontal edges of each grid row, in cells of
    the output (each row summing to ``V``); ``ly`` ``(B, U, V+1)``: the vertical edges of each
    column (summing to ``U``). The mesh lies exactly on the output rectangle and does not fold
    along its rows and columns; unit lengths give the rigid mesh.

    Example:
        >>> float(lengths_to_motion(torch.ones(1, 3, 2), torch.ones(1, 2, 3)).abs().max())
        0.0
    """
    b, r, v = lx.shape
    u = ly.shape[1]
    x = torch.cat([lx.new_zeros(b, r, 1), lx.cumsum(-1)], -1)  # (B, U+1, V+1)
    y = torch.cat([ly.new_zeros(b, 1, v + 1), ly.cumsum(-2)], -2)
    jx = torch.arange(v + 1, device=lx.device, dtype=lx.dtype)
    iy = torch.arange(u + 1, device=lx.device, dtype=lx.dtype)[:, None]
    return torch.stack([x - jx, y - iy], -1)
