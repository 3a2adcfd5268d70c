"""Scene TOML loading and validation (no solver needed)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from ct2fibre._shared.errors import InputError
from solver.scene import LOAD_KINDS, NODE_CHAIN_LOADS, Scene, load_scene, scene_from_dict, scene_to_toml

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

DESIGN_SCENE = """
[geometry]
fibres = "fibres.csv"
fibre_radius_um = 5
element_length_um = 15
[material]
[contact]
friction = 0.3
[load]
kind = "yarn-tension"
end_rotation = "restricted"
strain = 0.3
rate_mm_per_min = 100
mass_scaling = 1e9
[output]
history = ["force", "energy"]
fibres = ["max_principal_stress", "friction", "normal_force", "migration"]
frames = 10
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


def test_design_md_scene_loads_with_its_exact_keys(tmp_path):
    s = load_scene(_write(tmp_path, DESIGN_SCENE))
    assert s.geometry.fibres == "fibres.csv"
    assert s.resolve(s.geometry.fibres) == tmp_path.resolve() / "fibres.csv"
    assert s.geometry.fibre_radius_um == 5 and s.geometry.element_length_um == 15
    assert s.contact is not None and s.contact.friction == 0.3
    assert s.load.kind == "yarn-tension" and s.load.end_rotation == "restricted"
    assert s.load.strain == 0.3 and s.load.rate_mm_per_min == 100 and s.load.mass_scaling == 1e9
    assert s.load.rate_m_per_s == pytest.approx(100e-3 / 60)
    assert s.output.history == ("force", "energy")
    assert s.output.fibres == ("max_principal_stress", "friction", "normal_force", "migration")
    assert s.output.frames == 10
    assert s.material.name == "PET" and s.material.strength == 658e6
    assert s.name == "scene"


def test_defaults_follow_the_study():
    s = scene_from_dict({"geometry": {"helix": {}}})
    assert s.contact is None  # no [contact]: no contact at all
    assert (s.load.strain, s.load.rate_mm_per_min, s.load.mass_scaling) == (0.3, 100.0, 1e9)
    assert s.load.frictions == (0.1, 0.3, 0.5)


@pytest.mark.parametrize("examples", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_examples_validate(examples):
    s = load_scene(examples)
    assert isinstance(s, Scene)


@pytest.mark.parametrize(
    "patch, fragment",
    [
        ({"load": {"kind": "yarn-stretch"}}, "[load] kind = 'yarn-stretch' is not allowed; use one of: 'yarn-tension'"),
        ({"load": {"end_rotation": "clamped"}}, "'restricted', 'free'"),
        ({"load": {"strain": -0.1}}, "[load] strain must be > 0"),
        ({"load": {"rate_mm_per_min": "fast"}}, "[load] rate_mm_per_min must be a number"),
        ({"load": {"mass_scaling": 0.5}}, "[load] mass_scaling must be ≥ 1"),
        ({"load": {"frictions": []}}, "[load] frictions must be a non-empty list"),
        ({"load": {"speed": 1}}, "[load] has unknown key(s) 'speed'; allowed keys: kind"),
        ({"output": {"history": ["force", "stress"]}}, "[output] history = 'stress' is not allowed"),
        ({"output": {"fibres": "friction"}}, "[output] fibres must be a list of strings"),
        ({"output": {"frames": 2.5}}, "[output] frames must be an integer"),
        ({"contact": {"friction": -1}}, "[contact] friction must be ≥ 0"),
        ({"contact": {"pairing": "edges"}}, "[contact] pairing = 'edges' is not allowed; use one of: 'auto', 'groups', 'nodes', 'node-chain'"),
        ({"contact": {"threads": "gpu"}}, "[contact] threads = 'gpu' is not allowed; use one of: 'auto', 'serial'"),
        ({"contact": {"damping_ratio": 1.5}}, "[contact] damping_ratio must be ≤ 1"),
        ({"contact": {"damping_ratio": -0.1}}, "[contact] damping_ratio must be ≥ 0"),
        ({"solver": {"energy_guard": "yes"}}, "[solver] energy_guard must be true or false"),
        ({"material": {"name": "steel"}}, "[material] name = 'steel' is not allowed; use one of: 'PET', 'carbon'"),
        ({"material": {"E1_Pa": 0}}, "[material] E1_Pa must be > 0"),
        ({"geometry": {"helix": {"n_fibres": 0}}}, "[geometry.helix] n_fibres must be ≥ 1"),
        ({"geometry": {"fibres": "a.csv", "helix": {}}}, "[geometry] needs exactly one fibre source"),
        ({"geometry": {"phantom": {"preset": "tiny", "params": {"n_slice": 9}}}},
         "[geometry.phantom.params] unknown phantom parameter(s) n_slice; known:"),
        ({"geometry": {"phantom": {"params": 9}}}, "[geometry.phantom] params must be a table"),
        ({"geometry": {}}, "[geometry] needs exactly one fibre source"),
        ({"geometry": {"helix": {}, "element_length_um": -15}}, "[geometry] element_length_um must be > 0"),
        ({"meshing": {}}, "unknown section(s) 'meshing'"),
        ({"sweep": {"contact.mu": [0.1]}}, "sweep/override key 'contact.mu' is not a scene key"),
        ({"sweep": {"contact.friction": 0.1}}, "[sweep] 'contact.friction' must be a non-empty list"),
    ],
)
def test_bad_keys_name_the_key_and_allowed_values(patch, fragment):
    d = {"geometry": {"helix": {}}}
    for sec, body in patch.items():
        d[sec] = body
    with pytest.raises(InputError) as exc:
        scene_from_dict(d)
    assert fragment in str(exc.value)


def test_cross_section_checks():
    with pytest.raises(InputError, match=r"needs a \[contact\] table"):
        scene_from_dict({"geometry": {"helix": {}}, "output": {"fibres": ["friction"]}})
    with pytest.raises(InputError, match="friction-study' needs a \\[contact\\]"):
        scene_from_dict({"geometry": {"helix": {}}, "load": {"kind": "friction-study"}})
    with pytest.raises(InputError, match="sve-shear' needs \\[geometry.sve\\]"):
        scene_from_dict({"geometry": {"helix": {}}, "load": {"kind": "sve-shear"}})
    with pytest.raises(InputError, match="only with \\[load\\] kind = 'sve-shear'"):
        scene_from_dict({"geometry": {"sve": {}}})


def test_load_scene_file_errors(tmp_path):
    with pytest.raises(InputError, match="scene file not found"):
        load_scene(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scene(_write(tmp_path, "[geometry\nfibres = 1"))
    p = _write(tmp_path, "[geometry]\nfibres = 'x.csv'\n[load]\nkind = 'pull'\n")
    with pytest.raises(InputError) as exc:
        load_scene(p)
    assert str(exc.value).startswith(str(p)) and "[load] kind" in str(exc.value)


def test_toml_round_trip_and_overrides(tmp_path):
    s = load_scene(_write(tmp_path, DESIGN_SCENE + '\n[sweep]\n"load.end_rotation" = ["restricted", "free"]\n'))
    text = scene_to_toml(s)
    back = scene_from_dict(tomllib.loads(text), base_dir=s.base_dir)
    # the copy holds the absolute path, so it finds the CSV from anywhere
    assert Path(back.geometry.fibres).is_absolute()
    assert back.resolve(back.geometry.fibres) == s.resolve(s.geometry.fibres)
    assert back.load == s.load and back.output == s.output and back.sweep == s.sweep
    o = s.with_overrides({"contact.friction": 0.1, "load.end_rotation": "free"})
    assert o.contact.friction == 0.1 and o.load.end_rotation == "free" and o.sweep == {}
    assert s.contact.friction == 0.3  # frozen original untouched
    with pytest.raises(InputError, match="end_rotation"):
        s.with_overrides({"load.end_rotation": "sideways"})
    nc = scene_from_dict({"geometry": {"helix": {}}}).with_overrides({"contact.friction": 0.5})
    assert nc.contact.friction == 0.5


def test_contact_pairing_key_reaches_the_contact_provider():
    from solver.scenes._common import contact_providers

    for pairing in ("groups", "nodes", "node-chain"):
        sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {"pairing": pairing}})
        assert sc.contact.pairing == pairing
        (prov,) = contact_providers(sc, 1.0)
        assert prov.pairing == pairing
    # the default "auto": the node-chain contact for the tension loads, the group pairing for the
    # shear volume (crossings at any angle) and where a key asks for the group pairing
    sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {}})
    assert sc.contact.pairing == "auto"
    assert [p.pairing for p in contact_providers(sc, 1.0)] == ["node-chain"]
    c = sc.contact
    assert [c.pairing_for(k) for k in LOAD_KINDS] == ["node-chain" if k in NODE_CHAIN_LOADS else "groups"
                                                       for k in LOAD_KINDS]
    assert c.pairing_for("sve-shear") == "groups"
    for key, value in (("overclosure", "ramp"), ("smoothing_um", 0.05)):
        sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {key: value}})
        assert [p.pairing for p in contact_providers(sc, 1.0)] == ["groups"]


def test_contact_adaptive_skin_key_reaches_the_contact_provider():
    from solver.scenes._common import contact_providers

    for pairing in ("groups", "node-chain"):
        for value in (True, False):
            sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {"pairing": pairing, "adaptive_skin": value}})
            (prov,) = contact_providers(sc, 1.0)
            assert prov.adaptive_skin is value
    (prov,) = contact_providers(scene_from_dict({"geometry": {"helix": {}}, "contact": {}}), 1.0)
    assert prov.adaptive_skin is True
    with pytest.raises(InputError, match=r"\[contact\] adaptive_skin must be true or false"):
        scene_from_dict({"geometry": {"helix": {}}, "contact": {"adaptive_skin": "yes"}})


def test_contact_threads_key_reaches_the_contact_provider():
    from solver.scenes._common import contact_providers

    for threads, par, par_rb in (("serial", False, False), ("rebuild", False, True), ("parallel", True, True)):
        (prov,) = contact_providers(scene_from_dict({"geometry": {"helix": {}}, "contact": {"threads": threads}}), 1.0)
        assert (prov.parallel, prov.parallel_rebuild) == (par, par_rb)
    sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {}})
    assert sc.contact.threads == "auto"
    (prov,) = contact_providers(sc, 1.0)  # auto: BeamContact decides by model size (test_contact)
    assert (prov.parallel, prov.parallel_rebuild) == (None, None)


def test_contact_damping_key_reaches_the_contact_provider():
    from solver.scenes._common import contact_providers

    sc = scene_from_dict({"geometry": {"helix": {}}, "contact": {}})
    assert sc.contact.damping_ratio == 0.3  # the scenes' default (damps penalty chatter in dense yarns)
    for zeta in (0.0, 0.3, 1.0):
        (prov,) = contact_providers(scene_from_dict({"geometry": {"helix": {}}, "contact": {"damping_ratio": zeta}}), 1.0)
        assert prov.damping_ratio == zeta


def test_energy_guard_key_reaches_the_simulation():
    from solver.scenes._common import simulation_kwargs

    assert scene_from_dict({"geometry": {"helix": {}}}).solver.energy_guard is True  # the scenes' default
    for on in (True, False):
        kw = simulation_kwargs(scene_from_dict({"geometry": {"helix": {}}, "solver": {"energy_guard": on}}))
        assert kw["energy_guard"] is on
