"""The tables of the episode database and its schema version."""

SCHEMA_VERSION = 3
# Version 3 added the ``branches`` table (the skill selected and the branches taken at
# selecting and bifurcating stages); a version 2 file is refused like any other version.
SQLITE_HEADER = b"SQLite format 3\x00"
STATUSES = ("running", "done", "failed")
FINISHED = ("done", "failed")

SCHEMA = (
    """CREATE TABLE meta (
        key   TEXT PRIMARY KEY,
        value TEXT
    )""",
    """CREATE TABLE episodes (
        id            INTEGER PRIMARY KEY AUTOINCREMENT,
        episode_index INTEGER NOT NULL UNIQUE,
        task_name     TEXT,
        task_hash     TEXT,
        seed          INTEGER NOT NULL,
        status        TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')),
        reason        TEXT,
        total_reward  REAL,
        started       REAL NOT NULL,
        ended         REAL
    )""",
    "CREATE INDEX episodes_by_reward ON episodes (status, total_reward)",
    """CREATE TABLE observations (
        id         INTEGER PRIMARY KEY,
        episode    INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        stage      TEXT NOT NULL,
        state_dim  INTEGER NOT NULL,
        state      BLOB NOT NULL,
        action_dim INTEGER,
        action     BLOB,
        reward     REAL,
        UNIQUE (episode, stage)
    )""",
    """CREATE TABLE plans (
        id         INTEGER PRIMARY KEY,
        episode    INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        stage      TEXT NOT NULL,
        planner    TEXT NOT NULL,
        value      REAL,
        seconds    REAL,
        iterations INTEGER
    )""",
    "CREATE INDEX plans_by_episode ON plans (episode)",
    """CREATE TABLE branches (
        episode INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        stage   TEXT NOT NULL,
        kind    TEXT NOT NULL CHECK (kind IN ('selection', 'bifurcation')),
        taken   TEXT NOT NULL,
        PRIMARY KEY (episode, stage)
    )""",
    """CREATE TABLE states (
        episode INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        name    TEXT NOT NULL,
        data    BLOB NOT NULL,
        PRIMARY KEY (episode, name)
    )""",
)
TABLES = {"meta", "episodes", "observations", "plans", "branches", "states"}
EPISODE_COLUMNS = (
    "id, episode_index, task_name, task_hash, seed, status, reason, total_reward, started, ended"
)


_NUMBER = "IN ('integer', 'real')"
_VECTOR = "typeof({v}) != 'blob' OR typeof({d}) != 'integer' OR length({v}) != 8 * {d}"
#: Table -> a WHERE clause true for the rows holding a value no tddp writes.
CONTENT_CHECKS = {
    "episodes": (
        "typeof(episode_index) != 'integer' OR typeof(seed) != 'integer' "
        f"OR typeof(started) NOT {_NUMBER} "
        f"OR (total_reward IS NOT NULL AND typeof(total_reward) NOT {_NUMBER}) "
        f"OR (ended IS NOT NULL AND typeof(ended) NOT {_NUMBER}) "
        "OR (reason IS NOT NULL AND typeof(reason) != 'text') "
        "OR (task_name IS NOT NULL AND typeof(task_name) != 'text') "
        "OR (task_hash IS NOT NULL AND typeof(task_hash) != 'text')"
    ),
    "observations": (
        "typeof(stage) != 'text' OR "
        + _VECTOR.format(v="state", d="state_dim")
        + " OR (action IS NOT NULL AND ("
        + _VECTOR.format(v="action", d="action_dim")
        + f")) OR (reward IS NOT NULL AND typeof(reward) NOT {_NUMBER})"
    ),
    "plans": (
        "typeof(stage) != 'text' OR typeof(planner) != 'text' "
        f"OR (value IS NOT NULL AND typeof(value) NOT {_NUMBER}) "
        f"OR typeof(seconds) NOT {_NUMBER} OR typeof(iterations) != 'integer'"
    ),
    "states": "typeof(data) != 'blob' OR typeof(name) != 'text'",
}
