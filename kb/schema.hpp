// The knowledge base's tables, versioned in PRAGMA user_version and upgraded in place.
#pragma once

#include "kb/sqlite.hpp"

#include <filesystem>
#include <functional>

namespace rapport::kb {

// The schema version this build writes.
int current_schema_version();
// Told (from, to) before an existing knowledge base is upgraded: a large one takes a while.
using UpgradeNotice = std::function<void(int from, int to)>;
// Brings the database up to `target` (default: current) in one write transaction (a second
// process doing the same waits for it, then finds nothing to do); a newer database than this
// build knows is an error. `notice` is told only when an existing file really is upgraded.
void migrate(Database& db, int target = -1, const UpgradeNotice& notice = {});
int schema_version(Database& db);
// The folder of the database's file, absolute with symbolic links resolved (rule files are
// keyed relative to it: rule_file_key); empty for a database in memory.
std::filesystem::path folder_of(const Database& db);

} // namespace rapport::kb
