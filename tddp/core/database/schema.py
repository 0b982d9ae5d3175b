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
