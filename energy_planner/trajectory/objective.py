"""The energy measures a trajectory can minimize (thesis 3.1)."""
import enum


class Objective(enum.Enum):
    """Instantaneous energy consumption E(t), integrated over the motion (eq. 3.1.2).

    EFFORT: τᵀτ [N² m²].
    ENERGY_LOSS: Σ_j max(i_j v_j, 0) [W]: each motor's electrical input power; a braking
        motor's power is dissipated, not recovered.
    ENERGY_LOSS_SHARED_BUS: max(Σ_j i_j v_j, 0) [W]: the drives share a DC bus, so a
        braking joint feeds the joints that drive; only the net draw costs energy.
    """

    EFFORT = 'effort'
    ENERGY_LOSS = 'energy_loss'
    ENERGY_LOSS_SHARED_BUS = 'energy_loss_shared_bus'
