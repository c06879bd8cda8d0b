"""One propagation stage of DPI-Net: encoders, then L steps of relation and particle propagation."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch_geometric.nn import MessagePassing

from dpi.model import fused

RELATION_CHUNK = 2048  # relations encoded at a time on the fused path


def normed(norm: nn.LayerNorm | None, x: torch.Tensor) -> torch.Tensor:
    """x through `norm`, or as it is without one."""
    return x if norm is None else norm(x)


class MLP(nn.Sequential):
    """Linear layers, each followed by a ReLU (fused into one oneDNN call per layer where that applies)."""

    def __init__(self, sizes: list[int], fuse: bool = True):
        layers: list[nn.Module] = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
        super().__init__(*layers)
        self.fuse = fuse

    @property
    def layers(self) -> list[fused.Layer]:
        """(weight, bias, ReLU after it) of each Linear."""
        return [(layer.weight, layer.bias, True) for layer in self if isinstance(layer, nn.Linear)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return fused.linear_chain(x, self.layers, fused.way_for(x, self.fuse))


@dataclass(frozen=True)
class StageRelations:
    """One stage's relations in compact numbering: receivers and senders counted apart, relations sorted
    by receiver, so node-wise work runs on the nodes the stage touches only (30 roots, not every node).

    Shapes: receivers (R,), senders (S,) node indices; receiver (E,) in [0, R), sender (E,) in [0, S);
    order (E,): the input relations in this order; start (R + 1,): receiver r's relations are
    start[r]:start[r + 1]. `in_order`: order is every input relation as it came (0, 1, ..., E - 1), so
    per-relation inputs need no gather.
    """

    receivers: torch.Tensor
    senders: torch.Tensor
    receiver: torch.Tensor
    sender: torch.Tensor
    order: torch.Tensor
    start: torch.Tensor
    in_order: bool

    @classmethod
    def of(cls, edge_index: torch.Tensor, receivers: torch.Tensor) -> StageRelations:
        """From global relations (row 0 sender, row 1 receiver) and the stage's receiver mask (n,) bool.
        Relations whose receiver is not in the mask are dropped (their effects would be discarded)."""
        receiver_nodes = receivers.nonzero().squeeze(1)
        local = torch.full_like(receivers, -1, dtype=torch.long)
        local[receiver_nodes] = torch.arange(len(receiver_nodes), device=receivers.device)
        receiver = local[edge_index[1]]
        kept = (receiver >= 0).nonzero().squeeze(1)
        receiver, order = receiver[kept], kept
        in_order = len(kept) == edge_index.shape[1]
        if not bool((receiver[1:] >= receiver[:-1]).all()):  # the builder's relations mostly come sorted
            receiver, by_receiver = torch.sort(receiver, stable=True)
            order, in_order = kept[by_receiver], False
        # the senders present, ascending, and each relation's rank among them (torch.unique without its sort)
        global_sender = edge_index[0].index_select(0, order)
        present = torch.zeros_like(receivers).index_fill_(0, global_sender, True)
        sender_nodes = present.nonzero().squeeze(1)
        sender = (present.cumsum(0) - 1).index_select(0, global_sender)
        counts = torch.bincount(receiver, minlength=len(receiver_nodes))
        start = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
        return cls(receiver_nodes, sender_nodes, receiver, sender, order, start, in_order)

    def ordered(self, per_relation: torch.Tensor) -> torch.Tensor:
        """Rows of a per-relation input in the stage's order (the input itself where in_order).
        Shapes: (E_all, d) -> (E, d)."""
        return per_relation if self.in_order else per_relation.index_select(0, self.order)


class PropagationStage(MessagePassing):
    """Multi-step propagation over one stage's relations (Li et al. 2019, Sec. 3).

    Per stage, encoders run once: c_i = f_P(x_i) for receivers and c_ij = f_R(r_ij) for relations.
    Each of `steps` steps then computes effects e_ij = relu(W_R [c_ij, h_i, h_j]) (`message`), sums
    them per receiver (`aggregate`, "add") and updates h_i = relu(W_P [c_i, sum_j e_ij] + h_i)
    (`update`). Nodes outside `receivers` keep h.

    W_R [c_ij, h_i, h_j] = W_c c_ij + W_i h_i + W_j h_j: the relation code's share (`relation_term`,
    with the bias) is fixed over the steps, and the effects' shares are computed per node
    (`receiver_term`, `sender_term`), then gathered per relation; W_P [c_i, .] likewise. (The effect
    size must equal `effect`: the weights are split into per-input blocks.) On a CPU the message and
    its sum run as one fused kernel (`message_and_aggregate`); `updated_receivers` chooses it or PyG's
    `propagate` (which calls the fused one by itself only for a sparse adjacency).

    `layer_norm` (not the paper's): LayerNorm on the particle code c_i, on the relation code c_ij and
    on each updated h_i, as GNS normalises its encoders and node updates to keep long rollouts stable;
    the per-relation effect stays relu(a + b + c), which the fused kernel computes.

    Shapes: h (n, effect), x (n, node_dim), edge_index (2, E) (row 0 sender j, row 1 receiver i),
    relation_features (E, relation_dim), receivers (n,) bool -> (n, effect).
    """

    def __init__(
        self,
        node_dim: int,
        relation_dim: int,
        steps: int,
        particle_hidden: int = 200,
        relation_hidden: int = 300,
        effect: int = 200,
        layer_norm: bool = False,
    ):
        super().__init__(aggr="add")
        self.steps = steps
        self.particle_encoder = MLP([node_dim, particle_hidden, particle_hidden])
        self.relation_encoder = MLP([relation_dim, relation_hidden, relation_hidden, relation_hidden])
        self.relation_propagator = nn.Linear(relation_hidden + 2 * effect, effect)
        self.particle_propagator = nn.Linear(particle_hidden + effect, effect)
        norms = (nn.LayerNorm(particle_hidden), nn.LayerNorm(relation_hidden), nn.LayerNorm(effect))
        self.particle_norm, self.relation_norm, self.effect_norm = norms if layer_norm else (None, None, None)

    def forward(
        self,
        h: torch.Tensor,
        x: torch.Tensor,
        edge_index: torch.Tensor,
        relation_features: torch.Tensor,
        receivers: torch.Tensor,
    ) -> torch.Tensor:
        stage = StageRelations.of(edge_index, receivers)
        particle_code = normed(self.particle_norm, self.particle_encoder(x.index_select(0, stage.receivers)))
        w_code, w_receiver, w_sender = self._split(self.relation_propagator, self.relation_encoder[-2].out_features)
        relation_term = self._relation_term(relation_features, stage, w_code)
        w_particle, w_effect = self._split(self.particle_propagator, particle_code.shape[1])
        particle_term = torch.addmm(self.particle_propagator.bias, particle_code, w_particle.T)
        h = h.clone()  # updated in place below: one copy per stage, not one per step
        for _ in range(self.steps):
            at_receivers = h.index_select(0, stage.receivers)
            updated = self.updated_receivers(
                stage,
                relation_term=relation_term,
                receiver_term=at_receivers @ w_receiver.T,
                sender_term=h.index_select(0, stage.senders) @ w_sender.T,
                particle_term=particle_term,
                at_receivers=at_receivers,
                w_effect=w_effect,
            )
            h.index_copy_(0, stage.receivers, updated.to(h.dtype))
        return h

    def updated_receivers(self, stage: StageRelations, **terms: torch.Tensor) -> torch.Tensor:
        """One step's updated receivers: the fused message and sum where that applies, else PyG's
        message, aggregate and update. Shapes: terms as `message` and `update` -> (R, effect)."""
        relation_term, receiver_term, sender_term = (
            terms.pop(k) for k in ("relation_term", "receiver_term", "sender_term")
        )
        if fused.effect_sums_usable(relation_term):
            aggregated = self.message_and_aggregate(stage, relation_term, receiver_term, sender_term)
            return self.update(aggregated, **terms)
        return self.propagate(
            torch.stack([stage.sender, stage.receiver]),
            size=(len(stage.senders), len(stage.receivers)),
            relation_term=relation_term[: len(stage.order)],
            receiver_term=receiver_term,
            sender_term=sender_term,
            **terms,
        )

    def message(
        self, relation_term: torch.Tensor, receiver_term_i: torch.Tensor, sender_term_j: torch.Tensor
    ) -> torch.Tensor:
        """e_ij = relu(W_c c_ij + b + W_i h_i + W_j h_j). Shapes: (E, effect) each -> (E, effect)."""
        return torch.relu(relation_term + receiver_term_i + sender_term_j)

    def message_and_aggregate(
        self, stage: StageRelations, relation_term: torch.Tensor, receiver_term: torch.Tensor, sender_term: torch.Tensor
    ) -> torch.Tensor:
        """sum_j e_ij per receiver in one pass (fused.effect_sums), relations sorted by receiver.
        Shapes: (E or more, effect), (R, effect), (S, effect) -> (R, effect)."""
        return fused.effect_sums(relation_term, receiver_term, sender_term, stage.start, stage.sender)

    def update(
        self, aggregated: torch.Tensor, particle_term: torch.Tensor, at_receivers: torch.Tensor, w_effect: torch.Tensor
    ) -> torch.Tensor:
        """h_i = relu(W_p c_i + b + W_e sum_j e_ij + h_i) (then LayerNorm). Shapes: (R, effect) -> (R, effect)."""
        updated = torch.relu(torch.addmm(particle_term + at_receivers, aggregated.to(at_receivers.dtype), w_effect.T))
        return normed(self.effect_norm, updated)

    def _relation_term(self, relation_features: torch.Tensor, stage: StageRelations, w_code: torch.Tensor):
        """W_c c_ij + b with c_ij = f_R(r_ij), over the stage's relations in its order.
        Shapes: (E_all, relation_dim) -> (E, effect), or more rows with a gradient on a CPU."""
        bias = self.relation_propagator.bias
        code = [(w_code, bias, False)]

        def encoded(rows: torch.Tensor, way: str, out: torch.Tensor | None = None) -> torch.Tensor:
            encoder = self.relation_encoder.layers
            if self.relation_norm is None:
                return fused.linear_chain(rows, encoder + code, way, out=out)
            return fused.linear_chain(self.relation_norm(fused.linear_chain(rows, encoder, way)), code, way, out=out)

        if self.relation_encoder.fuse and fused.usable(relation_features):
            rows = stage.ordered(relation_features)
            # in chunks, whose activations stay in cache (1.25x on 300-wide paper-size encoders), each
            # written into its rows of the result; float32 for the effect sums (bf16 under autocast)
            term = rows.new_empty(len(rows), len(bias), dtype=torch.float32)
            for part, out in zip(rows.split(RELATION_CHUNK), term.split(RELATION_CHUNK)):
                encoded(part, "fused", out=out)
            return term
        if len(stage.order) and fused.trainable_usable(relation_features):
            # rows padded to a multiple of fused.ROW_BLOCK, so that oneDNN meets few shapes; the extra
            # rows copy relation 0, and the effect sums read the first E rows only (no gradient there)
            order = stage.order
            padded = torch.cat([order, order.new_zeros(-len(order) % fused.ROW_BLOCK)])
            return encoded(relation_features.index_select(0, padded), "trainable")
        return encoded(stage.ordered(relation_features), "plain")

    @staticmethod
    def _split(linear: nn.Linear, first: int) -> tuple[torch.Tensor, ...]:
        """Column blocks of a Linear's weight: the first `first` inputs, then equal effect-sized blocks."""
        weight = linear.weight
        effect = linear.out_features
        blocks = (weight[:, :first],) + tuple(weight[:, i : i + effect] for i in range(first, weight.shape[1], effect))
        return tuple(block.contiguous() for block in blocks)  # products with column slices would copy each step


class ReferencePropagationStage(PropagationStage):
    """The same stage computed the direct way, as the original release does: per relation, the relation
    code concatenated with the receiver's and the sender's effects, then the relation propagator; per
    receiver, its code concatenated with the summed effects, then the particle propagator. Same weights
    and outputs as PropagationStage (tests check 1e-5); kept as the baseline that fast paths are checked
    and timed against (`model.impl=reference`).

    Shapes: as PropagationStage.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.particle_encoder.fuse = self.relation_encoder.fuse = False

    def forward(
        self,
        h: torch.Tensor,
        x: torch.Tensor,
        edge_index: torch.Tensor,
        relation_features: torch.Tensor,
        receivers: torch.Tensor,
    ) -> torch.Tensor:
        particle_code = normed(self.particle_norm, self.particle_encoder(x[receivers]))
        relation_code = normed(self.relation_norm, self.relation_encoder(relation_features))
        sender, receiver = edge_index
        for _ in range(self.steps):
            effects = torch.relu(self.relation_propagator(torch.cat([relation_code, h[receiver], h[sender]], 1)))
            aggregated = torch.zeros_like(h).index_add_(0, receiver, effects.to(h.dtype))
            updated = torch.relu(
                self.particle_propagator(torch.cat([particle_code, aggregated[receivers]], 1)) + h[receivers]
            )
            updated = normed(self.effect_norm, updated)
            h = h.index_put((receivers,), updated.to(h.dtype))
        return h
