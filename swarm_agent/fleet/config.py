"""Fleet files: the UAV hosts a base station deploys to and starts over ssh.

More in docs/modules.md."""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, ValidationError
from pydantic_core import PydanticCustomError

from swarm_agent.config.errors import (
    ConfigError,
    Issue,
    Loc,
    from_validation_error,
    read_toml_file,
    show,
)
from swarm_agent.config.fields import ConfigModel, Integer, Number
from swarm_agent.config.profile import profile_from_document
from swarm_agent.config.toml_out import TomlWriteError, dump_toml
from swarm_agent.runtime.keys import KeyFileError, load_keyring

#: Names of the deployed files inside a host's working directory.
PROFILE_NAME = "profile.toml"
KEY_NAME = "fleet.key"
LOG_DIR = "logs"
PID_NAME = "agent.pid"

# Host names become local directory names (collect) and table rows: keep them plain.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,62}")
# DNS names, IPv4, IPv6 (with an optional %zone); never anything a shell would act on.
_ADDRESS = re.compile(r"[A-Za-z0-9_.:%-]{1,253}")
_USER = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]{0,31}")


def _check(pattern: re.Pattern[str], what: str) -> Any:
    def check(value: Any) -> Any:
        if isinstance(value, str) and not pattern.fullmatch(value):
            raise PydanticCustomError(
                "config_fleet", "{what} (got {got})", {"what": what, "got": show(value)}
            )
        return value

    return BeforeValidator(check)


def _workdir(value: Any) -> Any:
    if not isinstance(value, str):
        return value
    if "\0" in value or "\n" in value or "\r" in value:
        raise PydanticCustomError(
            "config_fleet", "must not contain NUL or line breaks (got {got})", {"got": show(value)}
        )
    if not (value.startswith("/") or value == "~" or value.startswith("~/")):
        raise PydanticCustomError(
            "config_fleet",
            "must be an absolute path or start with ~/ (got {got})",
            {"got": show(value)},
        )
    return value


def _command(value: Any) -> Any:
    words = [value] if isinstance(value, str) else value
    if isinstance(words, list) and all(isinstance(w, str) for w in words):
        if not words or any(not w or "\0" in w or "\n" in w for w in words):
            raise PydanticCustomError(
                "config_fleet",
                "must be a command: a non-empty string or list of strings without NUL or"
                " line breaks (got {got})",
                {"got": show(value)},
            )
        return words
    return value


def _known_hosts(value: Any) -> Any:
    if value is True:
        raise PydanticCustomError(
            "config_fleet",
            "must be a path or false (false turns off host key checking); leave it out"
            " for ~/.ssh/known_hosts",
            {},
        )
    return value


Name = Annotated[str, _check(_NAME, "must be letters, digits, '_', '.', '-' (at most 63)")]
Address = Annotated[str, _check(_ADDRESS, "must be a host name or an IP address")]
User = Annotated[str, _check(_USER, "must be a user name (letters, digits, '_', '.', '-')")]
Workdir = Annotated[str, BeforeValidator(_workdir)]
Command = Annotated[list[str], BeforeValidator(_command)]
Port = Annotated[Integer, Field(ge=1, le=65535)]
KnownHosts = Annotated[str | Literal[False], BeforeValidator(_known_hosts)]


class FleetSection(ConfigModel):
    """``[fleet]``: the key and the defaults for every host."""

    key_file: str
    """The fleet's radio key (``swarm-agent keygen FILE``), deployed to every host."""
    ssh_key: str | None = None
    """Default ssh identity file; none: the ssh agent and ~/.ssh/id_* as ssh would."""
    user: User | None = None
    """Default ssh user; none: the local user name."""
    port: Port = 22
    """Default ssh port."""
    workdir: Workdir = "~/swarm-agent"
    """Default working directory on the hosts (absolute, or ~/ for the user's home)."""
    swarm_agent: Command = Field(default_factory=lambda: ["swarm-agent"])
    """The swarm-agent command on the hosts: on PATH, a path such as
    /opt/swarm/.venv/bin/swarm-agent, or a list of words."""
    known_hosts: KnownHosts | None = None
    """Known-hosts file; none: ~/.ssh/known_hosts; false: no host key check (lab only)."""
    connect_timeout_s: Annotated[Number, Field(gt=0)] = 10.0
    """How long to wait for a host to answer."""
    stop_timeout_s: Annotated[Number, Field(gt=0)] = 30.0
    """How long ``stop`` waits for an agent to land and exit before killing it."""


class HostSection(ConfigModel):
    """``[[host]]``: one UAV's companion computer."""

    name: Name
    """Unique name (table rows, the folder ``collect`` writes)."""
    address: Address
    """Host name or IP address to ssh to."""
    profile: str
    """The UAV's mission profile, a local file."""
    port: Port | None = None
    user: User | None = None
    ssh_key: str | None = None
    workdir: Workdir | None = None
    swarm_agent: Command | None = None


class FleetFile(ConfigModel):
    """A whole fleet file."""

    fleet: FleetSection
    host: Annotated[list[HostSection], Field(min_length=1)]


@dataclass(frozen=True)
class Host:
    """One host, defaults filled in, its profile read and rewritten for deployment."""

    name: str
    address: str
    port: int
    user: str | None
    ssh_key: Path | None
    known_hosts: Path | Literal[False] | None
    workdir: str
    command: tuple[str, ...]
    profile_path: Path
    profile_text: str
    """The profile as deployed (``PROFILE_NAME``), TOML text."""
    uav_id: int
    connect_timeout_s: float
    stop_timeout_s: float

    @property
    def log_name(self) -> str:
        """The agent's JSON-lines log inside the log directory."""
        return f"uav{self.uav_id}.jsonl"


@dataclass(frozen=True)
class Fleet:
    """A validated fleet file."""

    source: str
    key_file: Path
    key_bytes: bytes
    hosts: tuple[Host, ...]

    def select(self, names: list[str] | None) -> tuple[Host, ...]:
        """The hosts named (in fleet-file order), or all; ValueError for an unknown name."""
        if not names:
            return self.hosts
        known = {h.name for h in self.hosts}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(
                f"{self.source}: no host named {', '.join(map(repr, unknown))}"
                f" (hosts: {', '.join(h.name for h in self.hosts)})"
            )
        return tuple(h for h in self.hosts if h.name in names)


def _local(base: Path, text: str) -> Path:
    p = Path(text).expanduser()
    return p if p.is_absolute() else base / p


def _host_label(document: dict[str, Any]) -> Any:
    hosts = document.get("host")

    def label(loc: Loc) -> str | None:
        if len(loc) == 2 and loc[0] == "host" and isinstance(loc[1], int):
            i = loc[1]
            name = None
            if isinstance(hosts, list) and i < len(hosts) and isinstance(hosts[i], dict):
                name = hosts[i].get("name")
            return f"host[{i}] ({name})" if isinstance(name, str) else f"host[{i}]"
        return None

    return label


def deployed_profile(path: Path, key_file: Path) -> tuple[str, int]:
    """The profile at ``path`` as deployed, TOML text, and its UAV id.

    The deployed copy's ``security.key_file`` is ``KEY_NAME`` and ``logging.dir`` is
    ``LOG_DIR`` (beside it in the working directory). It is validated here, with the
    local ``key_file`` standing in for the deployed one; raises ``ConfigError``.
    """
    source, document = read_toml_file(path)
    doc = copy.deepcopy(document)
    if isinstance(doc.get("security"), dict):
        doc["security"]["key_file"] = str(key_file.resolve())
    if not isinstance(doc.get("logging", {}), dict):
        raise ConfigError.single(source, "logging", "must be a table")
    doc.setdefault("logging", {})["dir"] = LOG_DIR
    profile = profile_from_document(doc, source, path.parent)
    if isinstance(doc.get("security"), dict):
        doc["security"]["key_file"] = KEY_NAME
    try:
        text = dump_toml(
            doc,
            header=f"Deployed by swarm-agent fleet from {path.name}; edit the original, not this.",
        )
    except TomlWriteError as exc:
        raise ConfigError.single(source, "", f"cannot rewrite for deployment: {exc}") from None
    return text, profile.id


def load_fleet(path: Path | str) -> Fleet:
    """Read and validate a fleet file, its hosts' profiles and the key; ``ConfigError``."""
    source, document = read_toml_file(path)
    base = Path(path).parent
    try:
        ff = FleetFile.model_validate(document)
    except ValidationError as exc:
        raise from_validation_error(
            source, exc, model=FleetFile, label=_host_label(document)
        ) from None
    f = ff.fleet
    issues: list[Issue] = []
    key_file = _local(base, f.key_file)
    key_bytes = b""
    try:
        load_keyring(key_file)
        key_bytes = key_file.read_bytes()
    except (KeyFileError, OSError) as exc:
        issues.append(Issue("fleet.key_file", str(exc)))
    known_hosts: Path | Literal[False] | None = False if f.known_hosts is False else None
    if isinstance(f.known_hosts, str):
        known_hosts = _local(base, f.known_hosts)
        if not known_hosts.is_file():
            issues.append(Issue("fleet.known_hosts", f"no such file: {known_hosts}"))
    hosts: list[Host] = []
    names: dict[str, int] = {}
    ids: dict[int, str] = {}
    for i, h in enumerate(ff.host):
        where = f"host[{i}] ({h.name})"
        if h.name in names:
            issues.append(Issue(f"{where}.name", f"duplicate: also host[{names[h.name]}]"))
        names.setdefault(h.name, i)
        ssh_key_text = h.ssh_key if h.ssh_key is not None else f.ssh_key
        ssh_key = _local(base, ssh_key_text) if ssh_key_text is not None else None
        if ssh_key is not None and not ssh_key.is_file():
            field = f"{where}.ssh_key" if h.ssh_key is not None else "fleet.ssh_key"
            issue = Issue(field, f"no such file: {ssh_key}")
            if issue not in issues:
                issues.append(issue)
        profile_path = _local(base, h.profile)
        text, uav_id = "", 0
        if key_bytes:
            try:
                text, uav_id = deployed_profile(profile_path, key_file)
            except ConfigError as exc:
                issues += [
                    Issue(f"{where}.profile", issue.render(exc.source)) for issue in exc.issues
                ]
        if uav_id:
            if uav_id in ids:
                issues.append(
                    Issue(f"{where}.profile", f"UAV id {uav_id} is also host {ids[uav_id]}'s")
                )
            ids.setdefault(uav_id, h.name)
        hosts.append(
            Host(
                name=h.name,
                address=h.address,
                port=h.port if h.port is not None else f.port,
                user=h.user if h.user is not None else f.user,
                ssh_key=ssh_key,
                known_hosts=known_hosts,
                workdir=h.workdir if h.workdir is not None else f.workdir,
                command=tuple(h.swarm_agent if h.swarm_agent is not None else f.swarm_agent),
                profile_path=profile_path,
                profile_text=text,
                uav_id=uav_id,
                connect_timeout_s=f.connect_timeout_s,
                stop_timeout_s=f.stop_timeout_s,
            )
        )
    if issues:
        raise ConfigError(source, issues)
    return Fleet(source=source, key_file=key_file, key_bytes=key_bytes, hosts=tuple(hosts))
