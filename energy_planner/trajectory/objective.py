"""What a trajectory can minimize: energy measures (thesis 3.1) or its duration."""
import enum


class Objective(enum.Enum):
    """Instantaneous energy consumption E(t), integrated over the motion (eq. 3.1.2), or
    the motion's duration.

    EFFORT: τᵀτ [N² m²].
    ENERGY_LOSS: Σ_j max(i_j v_j, 0) [W]: each motor's electrical input power; a braking
        motor's power is dissipated, not recovered.
    ENERGY_LOSS_SHARED_BUS: max(Σ_j i_j v_j, 0) [W]: the drives share a DC bus, so a
        braking joint feeds the joints that drive; only the net draw costs energy.
    TIME: E = 1: the duration itself [s]; the fastest motion that the B-spline
        parameterization allows within every limit, torque included (thesis 4.3.3, T1).
    """

    EFFORT = 'effort'
    ENERGY_LOSS = 'energy_loss'
    ENERGY_LOSS_SHARED_BUS = 'energy_loss_shared_bus'
    TIME = 'time'
