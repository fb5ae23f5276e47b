"""imrax: inertial microcavitation rheometry and histotripsy bubble mechanics in JAX.

float64 is the caller's choice: call `jax.config.update("jax_enable_x64", True)` first.

Names are imported on first use (PEP 562), so `import imrax` is cheap and the `imrax`
command can set up the environment (the program cache, `EQX_ON_ERROR`) before jax and
equinox are imported.
"""

import importlib
import importlib.metadata

try:
    __version__ = importlib.metadata.version("imrax")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover
    __version__ = "0.0.0"

#: public name -> (module, attribute); attribute None means the module itself.
_LAZY = {
    "forcing": (".forcing", None),
    "gas": (".gas", None),
    "gel": (".gel", None),
    "wall": (".wall", None),
    "presets": (".presets", None),
    "sweep": (".sweep", None),
    "scenes": (".scenes", None),
    "fields": (".fields", None),
    "cache": (".cache", None),
    "rheometry": (".rheometry", None),
    "Bubble": ("._bubble", "Bubble"),
    "Scales": ("._bubble", "Scales"),
    "AbstractInitialState": ("._initial", "AbstractInitialState"),
    "Equilibrium": ("._initial", "Equilibrium"),
    "FreeOscillation": ("._initial", "FreeOscillation"),
    "Medium": ("._medium", "Medium"),
    "RESULTS": ("._results", "RESULTS"),
    "RodasAdjoint": ("._adjoint", "RodasAdjoint"),
    "Rodas5P": ("._rosenbrock", "Rodas5P"),
    "simulate": ("._solve", "simulate"),
    "Trajectory": ("._trajectory", "Trajectory"),
    "HistotripsyPulse": (".forcing", "HistotripsyPulse"),
    "NoForcing": (".forcing", "NoForcing"),
    "TabulatedForcing": (".forcing", "TabulatedForcing"),
    "EnergyEquation": (".gas", "EnergyEquation"),
    "Isothermal": (".gas", "Isothermal"),
    "Polytropic": (".gas", "Polytropic"),
    "ReducedHeatTransfer": (".gas", "ReducedHeatTransfer"),
    "VaporDiffusion": (".gas", "VaporDiffusion"),
    "NeoHookean": (".gel", "NeoHookean"),
    "Newtonian": (".gel", "Newtonian"),
    "QuadraticKelvinVoigt": (".gel", "QuadraticKelvinVoigt"),
    "NeoHookeanMaxwellArm": (".gel", "NeoHookeanMaxwellArm"),
    "QuadraticMaxwellArm": (".gel", "QuadraticMaxwellArm"),
    "NeoHookeanZener": (".gel", "NeoHookeanZener"),  # deprecated: NeoHookeanMaxwellArm
    "QuadraticZener": (".gel", "QuadraticZener"),  # deprecated: QuadraticMaxwellArm
    "StandardLinearSolid": (".gel", "StandardLinearSolid"),
    "QuadraticStandardLinearSolid": (".gel", "QuadraticStandardLinearSolid"),
    "OldroydB": (".gel", "OldroydB"),
    "KellerMiksis": (".wall", "KellerMiksis"),
    "KellerMiksisEnthalpy": (".wall", "KellerMiksisEnthalpy"),
    "Gilmore": (".wall", "Gilmore"),
    "RayleighPlesset": (".wall", "RayleighPlesset"),
    "parameter_names": ("._parameters", "parameter_names"),
    "preset": (".presets", "preset"),
    "with_parameters": ("._parameters", "with_parameters"),
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'imrax' has no attribute {name!r}") from None
    mod = importlib.import_module(module, __name__)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__():
    return __all__
