"""`glassfrac predict` and `glassfrac infer-speed`: the star-crack law from the command line."""

from __future__ import annotations

import math

import click

from ..calibrate._manifest import MAX_COUNT, check_impact
from ._common import (
    Quantity,
    emit_json,
    material_options,
    positive,
    resolve_material,
    table,
)


class _Level(click.FloatRange):
    """A probability strictly between 0 and 1. FloatRange alone lets NaN through (every
    comparison with NaN is false): predict then failed deep inside, infer-speed answered a
    speed of 1e9 m/s with no interval."""

    name = "probability"

    def __init__(self):
        super().__init__(0.0, 1.0, min_open=True, max_open=True)

    def convert(self, value, param, ctx):
        level = super().convert(value, param, ctx)
        if math.isnan(level):
            self.fail(f"expected a probability strictly between 0 and 1 such as 0.9, got {value!r}",
                      param, ctx)
        return level


def _law_from(calibration):
    """The law to use: the calibration's posterior median, else the published defaults."""
    from ..physics import StarCrackLaw

    if calibration is None:
        return StarCrackLaw()
    return calibration.law()


def _load(path):
    if path is None:
        return None
    from ..calibrate import load_calibration

    return load_calibration(path)


_calibration_option = click.option(
    "--calibration", "calibration_file", type=click.Path(dir_okay=False),
    help="Calibration file from `glassfrac calibrate`: use its law and add posterior intervals.")


@click.command("predict")
@material_options
@click.option("--thickness", type=Quantity("length"), required=True, help="Plate thickness, e.g. '4 mm' (at most 1 m).")
@click.option("--speed", type=Quantity("speed"), required=True, help="Normal impact speed, e.g. '10 m/s' or '36 km/h' (at most 10 km/s).")
@click.option("--impactor-mass", type=Quantity("mass"), help="Impactor mass, e.g. '145 g' (gives the kinetic energy).")
@click.option("--impactor-diameter", type=Quantity("length"), help="Impactor diameter, e.g. '74 mm' (with the mass, gives the contact time).")
@click.option("--level", type=_Level(), default=0.9, show_default=True, help="Probability of the count interval.")
@_calibration_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
def predict_cmd(material_name, material_file, youngs, poisson, density, fracture_energy, toughness,
                thickness, speed, impactor_mass, impactor_diameter, level, calibration_file, as_json):
    """Predict the radial cracks of an impact from the star-crack law."""
    for name, value, unit in [("--thickness", thickness, "m"),
                              ("--impactor-mass", impactor_mass, "kg"),
                              ("--impactor-diameter", impactor_diameter, "m")]:
        positive(name, value, unit)
    positive("--speed", speed, "m/s", allow_zero=True)
    check_impact(thickness, speed, thickness_name="--thickness", speed_name="--speed")
    if impactor_diameter is not None and impactor_mass is None:
        raise click.BadParameter("needs --impactor-mass too", param_hint="--impactor-diameter")
    material = resolve_material(material_name, material_file, youngs, poisson, density,
                         fracture_energy, toughness)
    from ..physics import predict

    calibration = _load(calibration_file)
    law = _law_from(calibration)
    result = predict(material, thickness, speed, law=law, impactor_mass=impactor_mass,
                     impactor_diameter=impactor_diameter, level=level)
    lo, hi = (int(result.n_radial_interval[0]), int(result.n_radial_interval[1]))
    out = {
        "plate_modulus_Pa": float(result.plate_modulus),
        "wave_speed_m_s": float(result.wave_speed),
        "v_star": float(result.v_star),
        "n_radial_mean": float(result.n_radial_mean),
        "n_radial_interval": [lo, hi],
        "interval_level": level,
        "law": {"k": float(law.k), "beta": float(law.beta), "dispersion": float(law.dispersion)},
        "material": material.to_dict(),
        "inputs": {
            "thickness_m": thickness,
            "speed_m_s": speed,
            "impactor_mass_kg": impactor_mass,
            "impactor_diameter_m": impactor_diameter,
        },
    }
    if calibration is not None:
        post = calibration.predict_count(material, thickness, speed, level=level)
        out["calibration"] = str(calibration_file)
        out["posterior"] = {
            "n_radial_mean_median": post["mean_median"],
            "n_radial_mean_interval": post["mean_interval"],
            "n_radial_interval": post["count_interval"],
            "level": level,
            "n_samples": post["n_samples"],
        }
    if impactor_mass is not None:
        out["kinetic_energy_J"] = float(result.kinetic_energy)
    if impactor_diameter is not None:
        out["contact_time_s"] = float(result.contact_time)
    if as_json:
        emit_json(out)
        return
    rows = [
        ("material", material.name),
        ("thickness", f"{thickness * 1e3:.4g} mm"),
        ("impact speed", f"{speed:.4g} m/s"),
        ("plate wave speed", f"{out['wave_speed_m_s']:.5g} m/s"),
        ("V*", f"{out['v_star']:.5g}"),
        ("radial cracks (mean)", f"{out['n_radial_mean']:.3g}"),
        (f"radial cracks ({level:.0%})", f"{lo} to {hi}"),
    ]
    if "posterior" in out:
        p = out["posterior"]
        rows.append((f"mean, posterior {level:.0%}",
                     f"{p['n_radial_mean_interval'][0]:.3g} to {p['n_radial_mean_interval'][1]:.3g}"))
        rows.append((f"radial cracks, posterior {level:.0%}",
                     f"{p['n_radial_interval'][0]} to {p['n_radial_interval'][1]}"))
    if "kinetic_energy_J" in out:
        rows.append(("kinetic energy", f"{out['kinetic_energy_J']:.4g} J"))
    if "contact_time_s" in out:
        rows.append(("Hertz contact time", f"{out['contact_time_s'] * 1e6:.4g} us"))
    click.echo(table(rows))


@click.command("infer-speed")
@click.option("--radials", type=int, required=True, help="Observed number of radial cracks (0 to 10000).")
@material_options
@click.option("--thickness", type=Quantity("length"), required=True, help="Plate thickness, e.g. '4 mm' (at most 1 m).")
@click.option("--level", type=_Level(), default=0.9, show_default=True, help="Probability of the speed interval.")
@_calibration_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
def infer_speed_cmd(radials, material_name, material_file, youngs, poisson, density,
                    fracture_energy, toughness, thickness, level, calibration_file, as_json):
    """Infer the impact speed that explains an observed count of radial cracks."""
    if radials < 0:
        raise click.BadParameter(f"a count must be >= 0, got {radials}", param_hint="--radials")
    if radials > MAX_COUNT:  # and beyond an int64, a traceback from JAX
        raise click.BadParameter(f"a count must be at most {MAX_COUNT} (no star crack has more "
                                 f"radials), got {radials}", param_hint="--radials")
    positive("--thickness", thickness, "m")
    check_impact(thickness, None, thickness_name="--thickness")
    material = resolve_material(material_name, material_file, youngs, poisson, density,
                         fracture_energy, toughness)
    from ..physics import infer_speed

    calibration = _load(calibration_file)
    law = _law_from(calibration)
    est = infer_speed(radials, material, thickness, law=law, level=level)
    out = {
        "speed_m_s": float(est.speed),
        "speed_interval_m_s": [float(est.interval[0]), float(est.interval[1])],
        "interval_level": level,
        "n_radial": radials,
        "law": {"k": float(law.k), "beta": float(law.beta), "dispersion": float(law.dispersion)},
        "material": material.to_dict(),
        "inputs": {"thickness_m": thickness, "radials": radials},
    }
    if calibration is not None:
        post = calibration.infer_speed(radials, material, thickness, level=level)
        out["calibration"] = str(calibration_file)
        out["posterior"] = {
            "speed_median_m_s": post["speed_median"],
            "speed_interval_m_s": post["speed_interval"],
            "speed_law_interval_m_s": post["law_interval"],
            "prior": "log-uniform in speed",
            "level": level,
            "n_samples": post["n_samples"],
        }
    if as_json:
        emit_json(out)
        return
    lo, hi = out["speed_interval_m_s"]
    click.echo(table([
        ("material", material.name),
        ("thickness", f"{thickness * 1e3:.4g} mm"),
        ("radial cracks", str(radials)),
        ("impact speed", f"{out['speed_m_s']:.4g} m/s ({out['speed_m_s'] * 3.6:.4g} km/h)"),
        (f"speed ({level:.0%})", f"{lo:.4g} to {hi:.4g} m/s"),
    ] + ([(f"speed, posterior {level:.0%}",
           "{:.4g} to {:.4g} m/s".format(*out["posterior"]["speed_interval_m_s"]))]
         if "posterior" in out else [])))
