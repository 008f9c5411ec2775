// The knowledge base's tables, versioned in PRAGMA user_version and upgraded in place.
#pragma once

#include "kb/sqlite.hpp"

namespace rapport::kb {

// The schema version this build writes.
int current_schema_version();
// Brings the database up to `target` (default: current) in one transaction per step; a newer
// database than this build knows is an error.
void migrate(Database& db, int target = -1);
int schema_version(Database& db);

} // namespace rapport::kb
