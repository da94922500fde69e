"""The import direction of docs/architecture.md, read from the source with `ast`, and the docs' relative links.

Every import counts, at module level or inside a function (a lazy import is still a dependency), and
relative imports are resolved. The folders map onto import packages as pyproject.toml says: service/ is
`digitact.service`, clients/ is `digitact.clients`, learning/ is `digitact.learning`, digitact/ is `digitact`,
drake_models/ is `digitact.drake_models`, and client/digitact_client/ is the light client `digitact_client`.
"""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# folder → the import package it is installed as
PACKAGES = {
    "service": "digitact.service",
    "clients": "digitact.clients",
    "learning": "digitact.learning",
    "digitact": "digitact",
    "drake_models": "digitact.drake_models",
    "client/digitact_client": "digitact_client",
}

# The service's layers, top first: a layer may import itself and the layers after it, never one before it.
LAYERS = ("api", "core", "recognition", "estimation", "models")
# The service's modules outside the four sub-packages sit in the bottom layer with the robot model: they
# are the foundation everything else reads (the robot model, the chain's sample type, the robot-log format and
# its readers, filters and the compiled loops' helper, config files, atomic writes).
MODELS_LAYER = ("models", "samples", "filters", "compiled", "logs", "atomic_files", "config_files", "recordings")

# Third-party packages the light client must not need (it installs with grpcio, protobuf and numpy only).
HEAVY = ("torch", "pydrake", "scipy")

# Imports that break a rule today, each with why it is still there. The test fails on any import that
# breaks a rule and is not listed here, and on an entry here that no longer occurs (then delete it).
# Keyed by (importing file, imported module).
ALLOWED = {
    # --- within the service: a lower layer importing a higher one
    # check-signals predicts the segmenter's thresholds from its config; service/estimation/ is another helper's
    ("service/estimation/signal_check.py", "digitact.service.recognition.segmentation"),
    # --- clients/ importing the service. The bridges, the simulated robot and the Drake simulation stand on
    # the service's robot model (service/models.py: the Drake plant, joint limits, frame names, NUM_JOINTS)
    # and its robot-log format; moving those out of service/ into a shared package is one refactor, not done.
    ("clients/commanded_motion.py", "digitact.service.models"),  # NUM_JOINTS, the arm's joint count
    ("clients/rate_limiter.py", "digitact.service.models"),  # limits every step by the model's joint limits
    ("clients/lcm_wire.py", "digitact.service.models"),  # NUM_JOINTS for the LCM messages' arrays
    ("clients/lcm_wire.py", "digitact.service.recordings"),  # IIWA_STATUS, the recordings reader's channel
    ("clients/lcm_bridge.py", "digitact.service.recordings.readers"),  # batches statuses in the reader's Messages
    ("clients/lcm_robot.py", "digitact.service.models"),  # the LCM sim arm's limits come from RobotModel
    ("clients/sim_robot.py", "digitact.service.models"),  # the simulated robot builds its plant from RobotModel
    ("clients/sim_robot_lcm.py", "digitact.service.models"),  # NUM_JOINTS
    ("clients/replay.py", "digitact.service.logs"),  # replays a RobotLog, the service's robot-log format
    ("clients/simulation/arm.py", "digitact.service.models"),  # the simulated arm is the robot model's plant
    ("clients/simulation/contact_truth.py", "digitact.service.models"),  # the pad surface frame's name
    ("clients/simulation/controllers.py", "digitact.service.models"),  # impedance control on RobotModel
    ("clients/simulation/live.py", "digitact.service.models"),  # NUM_JOINTS
    ("clients/simulation/model_error.py", "digitact.service.models"),  # perturbs the model's links and pad body
    ("clients/simulation/motion.py", "digitact.service.models"),  # NUM_JOINTS
    ("clients/simulation/pad_force.py", "digitact.service.models"),  # the pad surface frame's name
    ("clients/simulation/poses.py", "digitact.service.models"),  # inverse kinematics on the robot model
    ("clients/simulation/scenario_files.py", "digitact.service.models"),  # NUM_JOINTS for `move` steps
    ("clients/simulation/scenarios.py", "digitact.service.models"),  # home and offset poses of RobotModel
    ("clients/simulation/sensors.py", "digitact.service.models"),  # NUM_JOINTS
    ("clients/simulation/sensors.py", "digitact.service.filters"),  # the vendor τ_ext low-pass, same filter
    ("clients/simulation/view.py", "digitact.service.models"),  # the pad surface frame's name in Meshcat
    ("clients/simulation/sessions.py", "digitact.service.models"),  # sessions are simulated on RobotModel
    ("clients/simulation/sessions.py", "digitact.service.logs"),  # a session is written as a robot log
    ("clients/simulation/sessions.py", "digitact.service.estimation.wrench"),  # pad Jacobian for the truth τ_ext
}


def source_files():
    """(path, folder, package) of every Python file of the project (generated gRPC code and builds left out)."""
    for folder, package in PACKAGES.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            if {"generated", "build", "__pycache__"} & set(path.relative_to(REPO / folder).parts):
                continue
            yield path, folder, package


def module_name(path: Path, folder: str, package: str) -> str:
    parts = list(path.relative_to(REPO / folder).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([package, *parts])


MODULES = {module_name(path, folder, package): path for path, folder, package in source_files()}


def imports_of(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, relative ones resolved; `from X import name`
    counts as X.name when X.name is a module of the project."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((node.lineno, sub if sub in MODULES else target))
    return sorted(set(found))


def part(module: str) -> str:
    """Which part of the project a module is: client, clients, service, learning, cli, root, drake_models or
    other."""
    if module == "digitact_client" or module.startswith("digitact_client."):
        return "client"
    if module == "digitact":
        return "root"  # digitact/__init__.py: the version, nothing else (checked below)
    for prefix, name in (("digitact.clients", "clients"), ("digitact.service", "service"),
                         ("digitact.learning", "learning"), ("digitact.drake_models", "drake_models")):  # fmt: skip
        if module == prefix or module.startswith(prefix + "."):
            return name
    if module.startswith("digitact."):
        return "cli"  # the command line and its commands (digitact/)
    return "other"


def layer(module: str) -> int:
    """The service module's layer, 0 = api (top) … 4 = models (bottom)."""
    rest = module.removeprefix("digitact.service").lstrip(".").split(".")
    head = rest[0] if rest[0] else "models"  # the service package's own __init__
    if head in MODELS_LAYER:
        return LAYERS.index("models")
    assert head in LAYERS, f"{module}: a service module in no layer; place it in docs/architecture.md and here"
    return LAYERS.index(head)


def rule_broken(importer: str, imported: str) -> str | None:
    """Why importing `imported` from `importer` breaks docs/architecture.md's rules, or None."""
    src, dst = part(importer), part(imported)
    if dst == "other":
        if src == "client" and imported.split(".")[0] in HEAVY:
            return f"the light client must not need {imported.split('.')[0]}"
        return None
    if src == "client" and dst != "client":
        return "the light client imports nothing of the digitact distribution"
    if src == "clients" and dst in ("service", "cli", "learning"):
        return f"clients never import {dict(service='the service', cli='the command line', learning='learning/')[dst]}"
    if src == "service" and dst in ("clients", "cli", "learning"):
        # A server runs the trained model; training, datasets and experiments stay out of its imports.
        what = {"clients": "clients/", "cli": "the command line (digitact/)", "learning": "learning/"}[dst]
        return f"the service never imports {what}"
    if src == "learning" and dst == "cli":
        return "learning/ never imports the command line (the commands call learning, not the reverse)"
    if src == "drake_models" and dst != "drake_models":
        return "drake_models/ is data and imports nothing of the project"
    if src == "root" and dst != "root":
        return "digitact/__init__.py holds the version and imports nothing"
    if src == dst == "service" and layer(imported) < layer(importer):
        return (
            f"{LAYERS[layer(importer)]} may not import {LAYERS[layer(imported)]} (service layers: {' → '.join(LAYERS)})"
        )
    return None


def violations() -> dict[tuple[str, str], list[str]]:
    found: dict[tuple[str, str], list[str]] = {}
    for module, path in MODULES.items():
        rel = str(path.relative_to(REPO))
        for line, imported in imports_of(path, module):
            if why := rule_broken(module, imported):
                found.setdefault((rel, imported), []).append(f"{rel}:{line} imports {imported}: {why}")
    return found


def test_every_service_module_has_a_layer():
    for module in MODULES:
        if part(module) == "service":
            layer(module)


def test_imports_follow_the_architecture():
    found = violations()
    new = [msg for key, msgs in sorted(found.items()) if key not in ALLOWED for msg in msgs]
    assert new == [], "imports against docs/architecture.md:\n" + "\n".join(new)


def test_the_allowlist_holds_only_imports_that_still_occur():
    stale = sorted(set(ALLOWED) - set(violations()))
    assert stale == [], f"no longer imported (delete these ALLOWED entries): {stale}"


def test_the_running_service_loads_no_learning_code():
    """At run time too: a server with its sessions and the shipped model loaded has imported nothing of
    learning/ (datasets, training, evaluation) nor the simulation's dataset code."""
    code = (
        "import sys\n"
        "import digitact.service.api.server, digitact.service.core.core, digitact.service.api.workers\n"
        "from digitact.service.recognition.default_model import load_default_model\n"
        "load_default_model()\n"
        "print(sorted(m for m in sys.modules if m.startswith('digitact.learning')))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert result.stdout.strip() == "[]", result.stdout


def test_the_rules_catch_a_new_violation():
    """The checker itself: an import against each rule is reported."""
    against = [
        ("digitact.service.models", "digitact.service.estimation.wrench"),
        ("digitact.service.logs", "digitact.service.recognition.online"),
        ("digitact.service.estimation.wrench", "digitact.service.core.session"),
        ("digitact.service.recognition.online", "digitact.service.api.servicer"),
        ("digitact.service.core.core", "digitact.clients.sim_robot"),
        ("digitact.service.api.server", "digitact.commands.serve"),
        ("digitact.clients.tasks.fruit_delivery", "digitact.service.core"),
        ("digitact.clients.sim_robot", "digitact.commands.common"),
        ("digitact_client.client", "digitact.service.api.converters"),
        ("digitact_client.client", "digitact.clients.client"),
        ("digitact_client.client", "torch"),
        ("digitact_client.samples", "pydrake.all"),
        ("digitact.service.recognition.model", "digitact.learning.training"),
        ("digitact.service.core.core", "digitact.learning.datasets"),
        ("digitact.clients.simulation.sessions", "digitact.learning.datasets"),
        ("digitact.learning.recipes", "digitact.commands.train"),
    ]
    for importer, imported in against:
        assert rule_broken(importer, imported), (importer, imported)
    allowed = [
        ("digitact.service.api.servicer", "digitact.service.models"),
        ("digitact.service.recognition.online", "digitact.service.estimation.estimator"),
        ("digitact.service.core.session", "digitact_client.events"),
        ("digitact.commands.demo", "digitact.clients.sim_robot"),
        ("digitact.commands.serve", "digitact.service.api.server"),
        ("digitact.clients.tasks.fruit_delivery", "digitact_client.events"),
        ("digitact.service.core.core", "digitact"),
        ("digitact_client.client", "grpc"),
        ("digitact.learning.datasets", "digitact.service.recognition.online"),
        ("digitact.learning.datasets", "digitact.clients.simulation.sessions"),
        ("digitact.commands.train", "digitact.learning.recipes"),
    ]
    for importer, imported in allowed:
        assert rule_broken(importer, imported) is None, (importer, imported)


# ---- the docs' relative links

# Pages linked before they exist, each with who is writing it; checked like any other once the file is there.
PENDING = {"docs/api.md": "the API contract, being written for issue 17 item 1"}

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)


def doc_files() -> list[Path]:
    files = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
    return files


def anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file."""
    text = FENCE.sub("", path.read_text())
    out = set()
    for heading in re.findall(r"^#{1,6}\s+(.+?)\s*#*$", text, re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", "")).replace(" ", "-")
        out.add(slug)
    return out


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: str(p.relative_to(REPO)))
def test_relative_links_point_at_files_that_exist(doc):
    broken = []
    for target in LINK.findall(FENCE.sub("", doc.read_text())):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("//"):
            continue  # http:, https:, mailto:
        file_part, _, anchor = target.partition("#")
        path = (doc.parent / file_part).resolve() if file_part else doc
        if not path.exists():
            if path.is_relative_to(REPO) and str(path.relative_to(REPO)) in PENDING:
                continue
            broken.append(f"{target}: no such file")
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            broken.append(f"{target}: no heading #{anchor} in {path.relative_to(REPO)}")
    assert broken == [], f"{doc.relative_to(REPO)}: broken links: {broken}"


if __name__ == "__main__":  # python tests/test_architecture.py: list every import against the rules
    for msgs in violations().values():
        print(*msgs, sep="\n")
    sys.exit(0)
