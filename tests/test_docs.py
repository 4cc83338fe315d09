"""The documentation cannot fall behind the code.

* The API reference (docs/api.md) builds with pdoc, without warnings, for every module of the package,
  and the pages of the public objects show their docstrings.
* docs/inputs.md defines every output key of every built-in model with its declared scale, its
  worked example of E is what granmodel computes, and its sketches are drawn by the project's script.
* LICENSE and CITATION.cff exist and agree with pyproject.toml.
"""
from __future__ import annotations

import dataclasses
import html.parser
import importlib
import inspect
import math
import pkgutil
import re
import shlex
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest
import yaml

import granmodel
from granmodel import Problem, registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
API_MD = DOCS / "api.md"
INPUTS_MD = DOCS / "inputs.md"
SKETCHES = DOCS / "sketches"


# --- API reference ---------------------------------------------------------------------------------
def pdoc_command() -> list[str]:
    """The build command of docs/api.md: its one command starting 'python -m pdoc -o', continued over
    lines ending in a backslash."""
    text = API_MD.read_text(encoding="utf-8").replace("\\\n", " ")
    lines = [line.strip() for line in text.splitlines() if line.strip().startswith("python -m pdoc -o ")]
    assert len(lines) == 1, f"docs/api.md must give exactly one 'python -m pdoc -o' command, found {len(lines)}"
    return shlex.split(lines[0])


def package_modules() -> list[str]:
    """Every module and subpackage of granmodel (what the reference must cover)."""
    names = ["granmodel"] + [m.name for m in pkgutil.walk_packages(granmodel.__path__, "granmodel.")]
    return [n for n in names if not any(part.startswith("_") for part in n.split("."))]


def page_path(site: Path, module: str) -> Path:
    return site.joinpath(*module.split(".")).with_suffix(".html")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The reference built by the command of docs/api.md into a temporary folder, warnings as errors."""
    cmd = pdoc_command()
    assert cmd[:3] == ["python", "-m", "pdoc"] and "-o" in cmd, cmd
    out = tmp_path_factory.mktemp("api")
    cmd[cmd.index("-o") + 1] = str(out)
    run = subprocess.run([sys.executable, "-W", "error", *cmd[1:]], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, f"pdoc failed (exit {run.returncode}):\n{run.stderr[-4000:]}"
    assert "warning" not in run.stderr.lower(), f"pdoc reported warnings:\n{run.stderr[-4000:]}"
    return out


class DocstringIndex(html.parser.HTMLParser):
    """The rendered docstrings of a pdoc page by object id ('Problem', 'Problem.replace'; the module's
    own docstring under ''), as plain text.  Source listings are not docstrings and are ignored."""

    IDENT = re.compile(r"^[A-Za-z_][\w.]*$")
    BLOCKS = {"p", "div", "li", "pre", "br", "h1", "h2", "h3", "h4", "h5", "h6", "table", "tr", "td", "th"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.docstrings: dict[str, str] = {}
        self.current = None
        self.depth = 0  # div nesting inside the docstring being read
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if self.depth:
            self.depth += tag == "div"
            if tag in self.BLOCKS:
                self.text.append(" ")
            return
        if tag == "section" and "module-info" in (attrs.get("class") or ""):
            self.current = ""
        elif attrs.get("id") and self.IDENT.match(attrs["id"]):
            self.current = attrs["id"]
        elif tag == "div" and "docstring" in (attrs.get("class") or "").split() and self.current is not None:
            self.depth, self.text = 1, []

    def handle_endtag(self, tag):
        if self.depth and tag in self.BLOCKS:
            self.text.append(" ")
        if self.depth and tag == "div":
            self.depth -= 1
            if not self.depth:
                self.docstrings.setdefault(self.current, plain("".join(self.text)))

    def handle_data(self, data):
        if self.depth:
            self.text.append(data)


def plain(text: str) -> str:
    """Text without markup (reST roles, backticks, emphasis, call parentheses), whitespace collapsed."""
    text = re.sub(r"(:py)?:[a-z]+:`", "`", text)
    text = re.sub(r"[`*_~()]", "", text)
    return " ".join(text.split())


def docstrings_of(site: Path, module: str) -> dict[str, str]:
    path = page_path(site, module)
    assert path.is_file(), f"no API page for {module} ({path.name})"
    index = DocstringIndex()
    index.feed(path.read_text(encoding="utf-8"))
    return index.docstrings


def first_line(obj) -> str:
    doc = inspect.getdoc(obj)
    name = getattr(obj, "__qualname__", obj)
    generated = dataclasses.is_dataclass(obj) and doc and doc.startswith(f"{obj.__name__}(")  # the signature only
    assert doc and not generated, f"{name} has no docstring of its own"
    return plain(doc.strip().split("\n\n")[0].splitlines()[0])


def public_objects():
    """(module, qualified name, object) of the public API: the top-level names, the base classes a plugin
    implements or uses, and the results and validation reports users read."""
    from granmodel.boundaries.base import Boundary, BoundaryParameters
    from granmodel.closures.base import Closure, ClosureSpec, IsotropicClosure, SecondMomentClosure
    from granmodel.closures.radial import RadialDistribution
    from granmodel.geometry.quadrature import CollisionRule
    from granmodel.layout import NamedLayout
    from granmodel.models.base import Coordinate, Output, ProblemSetup
    from granmodel.models.outputs import Outputs
    from granmodel.testing import Report, check_boundary, check_closure, check_model

    objs = [getattr(granmodel, name) for name in granmodel.__all__ if name != "__version__"]
    objs += [Boundary, BoundaryParameters, Closure, ClosureSpec, IsotropicClosure, SecondMomentClosure,
             RadialDistribution, CollisionRule, NamedLayout, Coordinate, Output, ProblemSetup, Outputs, Report,
             check_boundary, check_closure, check_model]
    return [obj for obj in objs if not inspect.ismodule(obj)]


def test_api_reference_covers_every_module(site):
    missing = [m for m in package_modules() if not page_path(site, m).is_file()]
    assert not missing, (f"modules without an API page: {', '.join(missing)}; add them to the pdoc command "
                         "in docs/api.md")
    assert len(package_modules()) > 20  # the walk found the package, not an empty folder


def test_api_pages_show_the_public_docstrings(site):
    checked = 0
    for obj in public_objects():
        module, name = obj.__module__, obj.__qualname__
        pages = [module] + (["granmodel"] if name in granmodel.__all__ else [])
        for page in pages:
            rendered = docstrings_of(site, page)
            assert name in rendered, f"{module}.{name} has no documented entry on the {page} page"
            assert first_line(obj) in rendered[name], (f"the {page} page does not show the docstring of "
                                                        f"{name}: {first_line(obj)!r}")
            checked += 1
        if inspect.isclass(obj):  # its own public methods and properties that have a docstring
            rendered = docstrings_of(site, module)
            for attr, member in vars(obj).items():
                member = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
                if attr.startswith("_") or not inspect.isfunction(member) or not inspect.getdoc(member):
                    continue
                key = f"{name}.{attr}"
                assert key in rendered and first_line(member) in rendered[key], \
                    f"the {module} page does not show the docstring of {key}"
                checked += 1
    assert checked > 60, checked


def test_api_module_pages_show_the_module_docstrings(site):
    for module in ("granmodel", "granmodel.registry", "granmodel.simulation", "granmodel.models.base",
                   "granmodel.closures", "granmodel.boundaries", "granmodel.testing"):
        rendered = docstrings_of(site, module)
        assert first_line(importlib.import_module(module)) in rendered.get("", ""), module


def test_docstring_index_reads_pdoc_markup():
    """The page reader finds docstrings by id and ignores source listings (guards the checks above)."""
    page = ('<section class="module-info"><div class="docstring"><p>Module <code>doc</code>.</p></div></section>'
            '<section id="Thing"><pre><span id="Thing-3">"""Source only."""</span></pre>'
            '<div class="docstring"><p>A <em>thing</em>, see <code>~<a href="#x">a.b</a></code>.</p>'
            '<div class="nested">more</div></div></section>')
    index = DocstringIndex()
    index.feed(page)
    assert index.docstrings == {"": "Module doc.", "Thing": "A thing, see a.b. more"}
    assert plain("A *thing*, see :class:`~a.b`.") == "A thing, see a.b."


# --- docs/inputs.md: output keys ----------------------------------------------------------------------
def builtin_models() -> dict:
    """The models granmodel itself registers (entry points of the granmodel distribution)."""
    names = [ep.name for ep in entry_points(group="granmodel.models") if ep.value.startswith("granmodel.")]
    return {name: registry.models[name] for name in names}


def table_rows(section: str) -> dict[str, str]:
    """Rows of the markdown tables under the heading ``section`` of docs/inputs.md, by their `key`."""
    text = INPUTS_MD.read_text(encoding="utf-8")
    match = re.search(rf"^#+ {re.escape(section)}\n(.*?)(?=^#+ )", text, flags=re.S | re.M)
    assert match, f"docs/inputs.md has no section '{section}'"
    rows = {}
    for line in match.group(1).splitlines():
        found = re.match(r"^\| `([^`]+)` \|", line)
        if found:
            rows[found.group(1)] = line
    return rows


@pytest.mark.parametrize("kind, section", [("summary_outputs", "Summary keys"), ("profile_outputs", "Profile keys")])
def test_inputs_md_defines_every_output_key(kind, section):
    models = builtin_models()
    assert {"isotropic", "anisotropic"} <= set(models), models
    rows = table_rows(section)
    for name, model in models.items():
        declared = getattr(model, kind)
        assert declared, f"{name} declares no {kind}"
        for out in declared:
            assert out.name in rows, f"docs/inputs.md, '{section}', has no row for {name}'s key `{out.name}`"
            cells = [c.strip() for c in rows[out.name].strip("|").split("|")]
            assert cells[2] == f"`{out.scale}`", (f"docs/inputs.md gives `{out.name}` the scale {cells[2]}; "
                                                  f"{name} declares `{out.scale}`")
            assert cells[1] and cells[3], f"docs/inputs.md: `{out.name}` needs a long name and a definition"


def test_inputs_md_defines_the_keys_named_in_the_issue():
    rows = table_rows("Summary keys")
    for key in ("beta_d", "beta", "q_base", "mass_flow_t"):
        assert key in rows


# --- docs/inputs.md: the worked example of E ----------------------------------------------------------
SIGMA_M, FREQUENCY_HZ, ENERGY, AMPLITUDE_MM = 0.002, 40.0, 4.0, 2.7303


def test_worked_example_of_e_is_what_granmodel_computes():
    text = INPUTS_MD.read_text(encoding="utf-8")
    for stated in ("2 mm grains", "40 Hz", "E = 4", f"**{AMPLITUDE_MM} mm**", f"amplitude_n_m: {AMPLITUDE_MM / 1e3:g}"):
        assert stated in text, f"docs/inputs.md no longer states {stated!r}"
    # the formula of the page, A = (6 E σ g)^½ / ω, gives the stated amplitude (g = 9.81 m/s², the default)
    omega = 2.0 * math.pi * FREQUENCY_HZ
    assert math.sqrt(6.0 * ENERGY * SIGMA_M * 9.81) / omega * 1e3 == pytest.approx(AMPLITUDE_MM, abs=5e-5)
    base = {"particles": {"restitution": 0.9, "diameter_m": SIGMA_M}, "bed": {"mass_holdup": 5},
            "boundary": {"kind": "flat", "restitution": 0.9}}
    harmonic = Problem.model_validate({**base, "vibration": {"frequency_hz": FREQUENCY_HZ,
                                                             "amplitude_n_m": AMPLITUDE_MM / 1e3}})
    beta = harmonic.beta()
    assert np.trace(beta) / 3.0 == pytest.approx(ENERGY, rel=5e-5)  # the amplitude is rounded to 0.1 µm
    assert beta[2, 2] == pytest.approx(3.0 * ENERGY, rel=5e-5)
    statistical = Problem.model_validate({**base, "vibration": {"energy": ENERGY, "theta_deg": 0}})
    np.testing.assert_allclose(beta, statistical.beta(), rtol=5e-5, atol=1e-12)


def test_conveyor_example_numbers():
    """E = 0.478, θ = 58.0° and ξ_nt = 0 (β_nt = V_n V_t) as docs/inputs.md states for the shipped example."""
    text = INPUTS_MD.read_text(encoding="utf-8")
    assert "E = 0.478, θ = 58.0°" in text
    beta = Problem.from_file(ROOT / "examples" / "conveyor_harmonic.toml").beta()
    assert f"{np.trace(beta) / 3.0:.3f}" == "0.478"
    assert f"{math.degrees(math.atan2(math.sqrt(beta[0, 0] + beta[1, 1]), math.sqrt(beta[2, 2]))):.1f}" == "58.0"
    assert beta[0, 2] == pytest.approx(math.sqrt(beta[0, 0] * beta[2, 2]), rel=1e-12)


# --- docs/inputs.md: sketches -------------------------------------------------------------------------
def test_sketches_are_drawn_by_the_script_and_shown(tmp_path):
    script = SKETCHES / "make_sketches.py"
    run = subprocess.run([sys.executable, "-W", "error", str(script), "--out", str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    drawn = sorted(p.name for p in tmp_path.glob("*.png"))
    committed = sorted(p.name for p in SKETCHES.glob("*.png"))
    assert drawn and drawn == committed, (drawn, committed)
    text = INPUTS_MD.read_text(encoding="utf-8")
    for name in committed:
        assert f"](sketches/{name})" in text, f"docs/inputs.md does not show sketches/{name}"
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- LICENSE and CITATION.cff -------------------------------------------------------------------------
def pyproject() -> dict:
    import tomllib  # Python >= 3.11 (granmodel reads TOML configs with it too)

    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def test_license_is_the_mit_license_of_pyproject():
    assert pyproject()["license"] == {"text": "MIT"}
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Copyright (c) 2026 the granmodel developers" in text
    assert 'THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND' in text


PERSON_KEYS = {"family-names", "given-names", "name-particle", "name-suffix", "affiliation", "address", "city",
               "country", "email", "orcid", "website", "alias", "region", "post-code", "tel", "fax"}
ENTITY_KEYS = {"name", "address", "city", "country", "email", "orcid", "website", "alias", "region", "post-code",
               "tel", "fax", "date-start", "date-end", "location"}


def check_authors(authors, where: str):
    assert isinstance(authors, list) and authors, f"{where}: authors must be a non-empty list"
    for a in authors:
        assert isinstance(a, dict) and a, f"{where}: an author must be a mapping"
        if "name" in a:  # an entity
            assert set(a) <= ENTITY_KEYS and isinstance(a["name"], str) and a["name"].strip(), (where, a)
        else:  # a person
            assert set(a) <= PERSON_KEYS and (a.get("family-names") or a.get("given-names")), (where, a)


def test_citation_cff_structure():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    for key in ("cff-version", "message", "title", "authors"):  # the required keys of CFF 1.2.0
        assert key in cff, f"CITATION.cff lacks '{key}'"
    assert cff["cff-version"] == "1.2.0"
    assert isinstance(cff["message"], str) and cff["message"].strip() and isinstance(cff["title"], str)
    check_authors(cff["authors"], "CITATION.cff")
    assert cff.get("type", "software") == "software"
    assert str(cff["version"]) == pyproject()["version"] == granmodel.__version__
    assert cff["license"] == "MIT"
    thesis = [r for r in cff.get("references", []) + ([cff["preferred-citation"]] if "preferred-citation" in cff
                                                      else []) if r.get("type") == "thesis"]
    assert len(thesis) == 1, "CITATION.cff must cite the thesis once (references or preferred-citation)"
    ref = thesis[0]
    for key in ("type", "title", "authors"):  # the required keys of a CFF reference
        assert key in ref, f"the thesis reference lacks '{key}'"
    assert ref["title"] == ("Kinetic Theory for Anisotropic Thermalization and Transport of Vibrated Granular "
                            "Materials")
    check_authors(ref["authors"], "the thesis reference")
    if "year" in ref:
        assert isinstance(ref["year"], int) and 1900 < ref["year"] < 2100
