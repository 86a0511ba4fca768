from simgap.models.effects.base import Effect as Effect
from simgap.models.effects.base import EffectRuntime as EffectRuntime
from simgap.models.effects.plant import Plant as Plant

__all__ = ["Effect", "EffectRuntime", "Plant"]
