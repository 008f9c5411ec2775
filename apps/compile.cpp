// `rapport compile`: rule bases to reward tables, masks, labels and solved policies on disk,
// one set per rule base; unchanged inputs are skipped, rule bases compiled in parallel.
//
// Each rule base's output folder is locked (flock on the folder itself) for the whole
// check-compile-write sequence, so two compiles into one folder take turns; the inputs are
// read once, under the lock, and the manifest names the hash of exactly those bytes and of
// every output it vouches for. Peak memory is bounded up front (max_memory_bytes): the tables,
// the MDP and its solution are held in memory, the text outputs are streamed to their files.
#include "apps/cli.hpp"
#include "apps/progress.hpp"
#include "apps/situations.hpp"

#include "engine/dynamics.hpp"
#include "engine/mdp.hpp"
#include "engine/npy.hpp"
#include "engine/solver.hpp"
#include "grammar/file_io.hpp"
#include "grammar/limits.hpp"
#include "grammar/reader.hpp"
#include "rules/error.hpp"
#include "rules/limits.hpp"
#include "rules/printable.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <limits>
#include <mutex>
#include <sys/file.h>
#include <sys/stat.h>
#include <thread>
#include <unistd.h>

namespace rapport::cli {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

// What one rule base may need: its tables, its MDP and the MDP's solution (engine's
// phase_mdp_bytes), estimated before anything is allocated. With -j N, N at once.
constexpr std::uint64_t max_memory_bytes = 8ULL << 30;

// The outputs a manifest vouches for, in the order they are written (the manifest last).
constexpr const char* output_names[] = {"rewards.npy", "valid.npy",  "states.csv",
                                        "actions.csv", "policy.csv", "policy.json"};
constexpr const char* manifest_name = "manifest.json";

struct Options {
    std::string domain;
    std::vector<std::string> rules;
    std::string out;
    std::string each;
    std::string combine = "specific";
    double discount = default_discount;
    unsigned jobs = 1;
    std::string user; // whose rules about one user apply; empty: the group's tables
};

struct Job {
    std::string name;                // for the report
    std::vector<std::string> shared; // the rule files given on the command line
    std::string own;                 // --each: the rule base's own file, in the folder
    fs::path out;
    Diagnostics diagnostics;
    std::string outcome;
    bool failed = false;    // exit 1
    bool io_failed = false; // exit 3
    bool refused = false;   // --each: an entry that is not compiled at all
};

std::string errno_text(int error) {
    return std::strerror(error);
}

// The FNV-1a of grammar::content_hash, fed piece by piece: outputs are hashed as they are
// written and checked as they are read back, never held whole in memory.
class Fnv1a {
public:
    void add(std::string_view bytes) {
        std::uint64_t h = h_; // a local: stores through the char data could alias a member
        for (const unsigned char c : bytes) {
            h ^= c;
            h *= 1099511628211ULL;
        }
        h_ = h;
    }
    std::string hex() const {
        char out[17];
        std::snprintf(out, sizeof out, "%016llx", static_cast<unsigned long long>(h_));
        return out;
    }

private:
    std::uint64_t h_ = 14695981039346656037ULL;
};

// --- The output folder ------------------------------------------------------------------

// Throws IoError unless `name` (lstat's `st` of it) is a folder or a link to one.
void require_folder(const std::string& name, struct stat& st) {
    if (S_ISLNK(st.st_mode) && ::stat(name.c_str(), &st) != 0) {
        if (errno == ENOENT) throw IoError(name + ": a dangling link");
        throw IoError(name + ": cannot follow the link: " + errno_text(errno));
    }
    if (!S_ISDIR(st.st_mode)) throw IoError(name + ": not a folder");
}

// Makes sure `dir` is a folder (or a link to one) that can be written into; `create` makes it
// and its missing parents, otherwise a missing one is only checked to be creatable (its
// nearest existing parent a folder that can be written into), so that nothing is made before
// the inputs are known to be good. Throws IoError naming the path: "not a folder", "a dangling
// link", "cannot create: ...", "cannot write into: ...".
void prepare_folder(const fs::path& dir, bool create, bool must_write = true) {
    const std::string name = dir.string();
    struct stat st {};
    if (::lstat(name.c_str(), &st) == 0) {
        require_folder(name, st);
        // access() sees read-only mounts (EROFS) and immutable folders (EPERM) even for root.
        if (must_write && ::access(name.c_str(), W_OK | X_OK) != 0)
            throw IoError(name + ": cannot write into: " + errno_text(errno));
        return;
    }
    if (errno != ENOENT) {
        if (errno == ENOTDIR) { // a parent is a file: name that one
            for (fs::path p = dir.parent_path(); !p.empty() && p != p.parent_path();
                 p = p.parent_path())
                if (::stat(p.c_str(), &st) == 0 && !S_ISDIR(st.st_mode))
                    throw IoError(p.string() + ": not a folder");
        }
        throw IoError(name + ": " + errno_text(errno));
    }
    fs::path parent = dir.parent_path();
    if (!create) {
        while (!parent.empty() && ::lstat(parent.c_str(), &st) != 0 && errno == ENOENT)
            parent = parent.parent_path();
        if (parent.empty()) {
            parent = ".";
            if (::lstat(".", &st) != 0) throw IoError(".: " + errno_text(errno));
        }
        require_folder(parent.string(), st);
        if (::access(parent.c_str(), W_OK | X_OK) != 0)
            throw IoError(name + ": cannot create: " + errno_text(errno));
        return;
    }
    if (!parent.empty() && parent != dir) prepare_folder(parent, true, false);
    if (::mkdir(name.c_str(), 0777) != 0) {
        if (errno == EEXIST) return prepare_folder(dir, true, must_write); // made meanwhile
        throw IoError(name + ": cannot create: " + errno_text(errno));
    }
}

// The folder without a trailing slash, so that parent_path() is its parent.
fs::path folder_path(const std::string& text) {
    fs::path p(text);
    while (!p.has_filename() && p.has_relative_path())
        p = p.parent_path();
    return p;
}

// One output, written to a temporary file beside it in pieces and renamed over it by
// commit(): the file is never seen half-written, and never held whole in memory.
class OutputFile {
public:
    struct Written {
        std::uint64_t bytes;
        std::string hash;
    };

    explicit OutputFile(fs::path path)
        : path_(std::move(path))
        , temp_(path_.string() + ".tmp.XXXXXX") {
        fd_ = ::mkstemp(temp_.data());
        if (fd_ < 0) fail("cannot create a temporary file beside it", errno);
        // mkstemp makes it 0600; as grammar::write_file_atomically has it, an existing output
        // keeps its mode and a new one gets 0666 less the umask.
        struct stat st {};
        ::fchmod(fd_, ::stat(path_.c_str(), &st) == 0 && S_ISREG(st.st_mode) ? st.st_mode & 07777
                                                                             : 0666 & ~umask_);
        buffer_.reserve(buffer_bytes);
    }
    ~OutputFile() {
        if (fd_ < 0) return;
        ::close(fd_);
        ::unlink(temp_.c_str());
    }
    OutputFile(const OutputFile&) = delete;
    OutputFile& operator=(const OutputFile&) = delete;

    void write(std::string_view bytes) {
        hash_.add(bytes);
        size_ += bytes.size();
        if (buffer_.size() + bytes.size() > buffer_bytes) flush();
        if (bytes.size() >= buffer_bytes)
            write_out(bytes);
        else
            buffer_.append(bytes);
    }

    Written commit() {
        flush();
        if (::fsync(fd_) != 0) fail("cannot flush to disk", errno);
        const int fd = fd_;
        fd_ = -1;
        if (::close(fd) != 0) {
            const int error = errno;
            ::unlink(temp_.c_str());
            fail("cannot close", error);
        }
        if (::rename(temp_.c_str(), path_.c_str()) != 0) {
            const int error = errno;
            ::unlink(temp_.c_str());
            fail("cannot replace", error);
        }
        return {size_, hash_.hex()};
    }

    // Read once, before any thread starts: umask() can only be read by setting it.
    static void read_umask() {
        umask_ = ::umask(0);
        ::umask(umask_);
    }

private:
    static constexpr std::size_t buffer_bytes = 1 << 20;
    static inline mode_t umask_ = 022;

    [[noreturn]] void fail(const char* what, int error) const {
        throw IoError(path_.string() + ": " + what + ": " + errno_text(error));
    }
    void flush() {
        write_out(buffer_);
        buffer_.clear();
    }
    void write_out(std::string_view bytes) {
        while (!bytes.empty()) {
            const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
            if (n < 0) {
                if (errno == EINTR) continue;
                fail("cannot write", errno);
            }
            bytes.remove_prefix(static_cast<std::size_t>(n));
        }
    }

    fs::path path_;
    std::string temp_;
    int fd_ = -1;
    std::string buffer_;
    Fnv1a hash_;
    std::uint64_t size_ = 0;
};

// Reads a regular file in pieces, passing each to `take`; false if it is not a regular file
// (never blocking on a FIFO, never following a link) or cannot be read.
template <typename Take>
bool read_regular(const fs::path& path, Take take) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOFOLLOW);
    if (fd < 0) return false;
    struct stat st {};
    bool ok = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && take(st, std::string_view());
    std::vector<char> buffer(ok ? 1 << 20 : 0);
    while (ok) {
        const ssize_t n = ::read(fd, buffer.data(), buffer.size());
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            ok = n == 0;
            break;
        }
        ok = take(st, std::string_view(buffer.data(), static_cast<std::size_t>(n)));
    }
    ::close(fd);
    return ok;
}

// The FNV-1a of a file; nullopt if it is not a regular file of `bytes` bytes.
std::optional<std::string> hash_of_file(const fs::path& path, std::uint64_t bytes) {
    Fnv1a hash;
    const bool ok = read_regular(path, [&](const struct stat& st, std::string_view piece) {
        hash.add(piece);
        return static_cast<std::uint64_t>(st.st_size) == bytes;
    });
    if (!ok) return std::nullopt;
    return hash.hex();
}

// --- The inputs -------------------------------------------------------------------------

// Why a rule file of --each's folder named `stem`.rules cannot give its output folder's name,
// or empty: the name must be one safe path component, so it may not be empty, start with '.'
// (a hidden file; `.`, `..` and the like would be the output folder itself or its parent) or
// hold anything printable() would escape ('/' cannot occur in a file name).
std::string unsafe_name(std::string_view stem) {
    if (stem.empty()) return "the name before .rules is empty, so its tables would have no folder";
    if (stem.front() == '.')
        return "its name starts with '.', which an output folder's name may not (rename it)";
    if (printable(stem) != stem) // a control character, or bytes that are not UTF-8
        return "its name holds a control character or bytes that are not UTF-8, which an output "
               "folder's name may not (rename it)";
    return {};
}

// Whether `real` (a resolved path) lies inside the resolved folder `folder`.
bool inside(const fs::path& real, const fs::path& folder) {
    const std::string f = folder.string(), r = real.string();
    return r.size() > f.size() && r.compare(0, f.size(), f) == 0 &&
           (f.back() == '/' || r[f.size()] == '/');
}

// Why an entry of --each's folder is not a rule file to compile, or empty. Looks without
// opening (so a FIFO or a device is never opened): a regular file, or a link to a regular file
// that is itself in the folder, is compiled. A link leaving the folder is refused, so that a
// diagnostic never quotes a file from elsewhere (a link to /etc/passwd).
std::string not_a_rule_file(const fs::path& entry, const fs::path& folder_real,
                            const std::string& folder_name) {
    struct stat st {};
    if (::lstat(entry.c_str(), &st) != 0) return "cannot be read: " + errno_text(errno);
    if (S_ISLNK(st.st_mode)) {
        if (::stat(entry.c_str(), &st) != 0) {
            if (errno == ENOENT) return "a dangling link";
            return "a link that cannot be followed: " + errno_text(errno);
        }
        std::error_code error;
        const fs::path real = fs::canonical(entry, error);
        if (error) return "a link that cannot be followed: " + error.message();
        if (!inside(real, folder_real))
            return "a link to a file outside " + printable(folder_name) +
                   "; only links within the folder are followed";
        if (S_ISDIR(st.st_mode)) return "a link to a folder, not to a rule file";
        if (!S_ISREG(st.st_mode)) return "a link to a special file, not to a rule file";
        return {};
    }
    if (S_ISDIR(st.st_mode)) return "a folder, not a rule file";
    if (!S_ISREG(st.st_mode)) return "a special file (FIFO, socket or device), not a rule file";
    return {};
}

// Reads a rule file of --each's folder once, checking again what not_a_rule_file checked, on
// the open descriptor this time: the file read is the one that was checked. A file over the
// size limit is a diagnostic, as grammar::load_source has it; a refused one throws IoError.
std::optional<SourceFile> read_own(const fs::path& entry, const fs::path& folder_real,
                                   const std::string& folder_name, Diagnostics& diagnostics) {
    const std::string name = entry.string();
    if (const std::string why = not_a_rule_file(entry, folder_real, folder_name); !why.empty())
        throw IoError(printable(name) + ": " + why);
    const int fd = ::open(name.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) throw IoError(printable(name) + ": cannot open: " + errno_text(errno));
    struct Closer {
        int fd;
        ~Closer() { ::close(fd); }
    } closer{fd};
    struct stat st {};
    if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))
        throw IoError(printable(name) + ": changed into something other than a rule file");
    char link[64];
    std::snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    std::error_code error;
    const fs::path real = fs::read_symlink(link, error); // where /proc is mounted
    if (!error && !inside(real, folder_real))
        throw IoError(printable(name) + ": now a link to a file outside the folder");
    SourceFile file{name, {}};
    char buffer[1 << 16];
    for (;;) {
        const ssize_t n = ::read(fd, buffer, sizeof buffer);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0) throw IoError(printable(name) + ": cannot read: " + errno_text(errno));
        if (n == 0) break;
        if (file.text.size() + static_cast<std::size_t>(n) > grammar::max_file_bytes) {
            diagnostics.add_file(Severity::error, name,
                                 "file is larger than the limit of " +
                                     std::to_string(grammar::max_file_bytes >> 20) + " MiB");
            return std::nullopt;
        }
        file.text.append(buffer, static_cast<std::size_t>(n));
    }
    return file;
}

// What the outputs are made from: the hashes of exactly the bytes compiled.
json inputs_of(const Options& o, const SourceFile& domain, const std::vector<SourceFile>& rules) {
    json m;
    m["rapport"] = RAPPORT_VERSION;
    m["combine"] = o.combine;
    m["discount"] = o.discount;
    if (!o.user.empty()) m["user"] = o.user; // absent: the group's tables, as before users
    m["domain"] = {{"path", o.domain}, {"hash", grammar::content_hash(domain.text)}};
    m["rules"] = json::array();
    for (const auto& f : rules)
        m["rules"].push_back({{"path", f.name}, {"hash", grammar::content_hash(f.text)}});
    return m;
}

// Whether the folder holds outputs of exactly these inputs: its manifest names them, and
// every output it lists is there with the size and hash it recorded.
bool up_to_date(const fs::path& out, const json& inputs) {
    std::string text; // missing, unreadable or not a small regular file: redo
    if (!read_regular(out / manifest_name, [&](const struct stat& st, std::string_view piece) {
            text += piece;
            return st.st_size < (1 << 20);
        }))
        return false;
    json manifest = json::parse(text, nullptr, false);
    if (!manifest.is_object() || !manifest.contains("outputs")) return false;
    const json outputs = manifest["outputs"];
    manifest.erase("outputs");
    if (manifest != inputs || !outputs.is_object()) return false;
    for (const char* name : output_names) {
        const auto it = outputs.find(name);
        if (it == outputs.end() || !it->is_object() || !(*it)["bytes"].is_number_unsigned() ||
            !(*it)["hash"].is_string())
            return false;
        const auto hash = hash_of_file(out / name, (*it)["bytes"].get<std::uint64_t>());
        if (!hash || *hash != (*it)["hash"].get<std::string>()) return false;
    }
    return true;
}

// --- Compiling --------------------------------------------------------------------------

std::string csv_line(const std::vector<std::string>& cells) {
    std::string s;
    for (const auto& c : cells)
        s += (s.empty() ? "" : ",") + c;
    return s + "\n";
}

std::uint64_t saturating_multiply(std::uint64_t a, std::uint64_t b) {
    if (a != 0 && b > std::numeric_limits<std::uint64_t>::max() / a)
        return std::numeric_limits<std::uint64_t>::max();
    return a * b;
}

std::string mib(std::uint64_t bytes) {
    return std::to_string(bytes >> 20) + " MiB";
}

// Removes temporary files an interrupted compile left beside the outputs (NAME.tmp.XXXXXX);
// only ever called under the folder's lock, so none of them is being written.
void remove_stale_temporaries(const fs::path& out) {
    std::error_code error;
    for (const auto& e : fs::directory_iterator(out, error)) {
        const std::string file = e.path().filename().string();
        for (const char* name : output_names)
            if (file.size() == std::strlen(name) + 11 && file.starts_with(name) &&
                file.compare(std::strlen(name), 5, ".tmp.") == 0)
                fs::remove(e.path(), error);
        if (file.size() == std::strlen(manifest_name) + 11 && file.starts_with(manifest_name) &&
            file.compare(std::strlen(manifest_name), 5, ".tmp.") == 0)
            fs::remove(e.path(), error);
    }
}

void compile_one(const Options& o, const fs::path& each_real, Job& job) {
    prepare_folder(job.out, true);
    const grammar::FolderLock lock(job.out.string(), [&] {
        std::fprintf(stderr,
                     "rapport: %s: another rapport compile is writing here; waiting for it\n",
                     printable(job.out.string()).c_str());
    });
    const auto started = std::chrono::steady_clock::now();

    // Every input read once, under the lock: what is hashed is what is compiled.
    const auto domain_file = grammar::load_source(o.domain, job.diagnostics);
    std::optional<Domain> domain;
    if (domain_file) domain = grammar::read_domain(*domain_file, job.diagnostics);
    if (!domain) {
        job.failed = true;
        job.outcome = "failed: errors in the domain file";
        return;
    }
    std::vector<SourceFile> sources;
    bool read = true;
    for (const auto& f : job.shared) {
        auto file = grammar::load_source(f, job.diagnostics);
        if (file)
            sources.push_back(std::move(*file));
        else
            read = false;
    }
    if (!job.own.empty()) {
        auto file = read_own(job.own, each_real, o.each, job.diagnostics);
        if (file)
            sources.push_back(std::move(*file));
        else
            read = false;
    }
    if (!read) {
        job.failed = true;
        job.outcome = "failed: errors in its rule files";
        return;
    }
    const json inputs = inputs_of(o, *domain_file, sources);
    if (up_to_date(job.out, inputs)) {
        job.outcome = "unchanged, skipped";
        return;
    }
    std::optional<RuleBase> rules = read_rule_base(sources, *domain, job.diagnostics);
    if (!rules) {
        job.failed = true;
        job.outcome = "failed: errors in its rule files";
        return;
    }
    sources.clear();
    const Schema schema(*domain, rules->activity);
    const Activity& activity = schema.activity();
    const engine::StateSpace space(schema);
    const engine::Dynamics dynamics(schema, *rules);
    const std::uint64_t bytes = engine::table_bytes(space);
    const std::string size = space.countable() ? std::to_string(space.states()) + " states x " +
                                                     std::to_string(activity.actions.size()) +
                                                     " actions, " + mib(bytes) + " of tables"
                                               : std::string("more than 2^64 states");
    if (bytes > engine::max_table_bytes) {
        job.failed = true;
        job.outcome = "failed: too large to tabulate (" + size +
                      "; the limit is 2 GiB); rapport policy --state and rapport explain answer "
                      "single situations";
        return;
    }
    // The memory needed at most, before any of it is taken: every action valid in its phase,
    // each with as many successors as the dynamics can give it.
    std::uint64_t successors = 0;
    for (std::size_t a = 0; a < activity.actions.size(); ++a)
        successors = std::min(std::numeric_limits<std::uint64_t>::max() - 1,
                              successors + std::min(std::numeric_limits<std::uint64_t>::max() / 2,
                                                    dynamics.max_successors(a)));
    const std::uint64_t memory =
        bytes +
        engine::phase_mdp_bytes(space.states(),
                                saturating_multiply(space.situations(), activity.actions.size()),
                                saturating_multiply(space.situations(), successors));
    if (memory > max_memory_bytes) {
        job.failed = true;
        job.outcome = "failed: would need up to " + mib(memory) +
                      " of memory for its tables, MDP and solution (" + size +
                      "; the limit is 8 GiB); rapport policy --state and rapport explain answer "
                      "single situations";
        return;
    }

    const auto combine = o.combine == "sum" ? engine::Combine::sum : engine::Combine::most_specific;
    const auto compiled = engine::compile_rewards(space, *rules, combine, o.user);
    const auto mdp = engine::build_phase_mdp(space, compiled, &dynamics);
    engine::SolverOptions solver;
    solver.discount = o.discount;
    solver.keep_q = false; // best_actions and policy.csv compute the Q they print, row by row
    const auto solution = engine::solve(mdp, solver);

    // From here until the new manifest, the outputs are not up to date.
    if (::unlink((job.out / manifest_name).c_str()) != 0 && errno != ENOENT)
        throw IoError((job.out / manifest_name).string() + ": cannot remove: " + errno_text(errno));
    remove_stale_temporaries(job.out);
    json written = json::object();
    auto done = [&](const char* name, OutputFile& file) {
        const auto w = file.commit();
        written[name] = {{"bytes", w.bytes}, {"hash", w.hash}};
    };
    {
        OutputFile f(job.out / "rewards.npy");
        f.write(engine::npy_header(compiled.rewards));
        f.write({reinterpret_cast<const char*>(compiled.rewards.data()),
                 static_cast<std::size_t>(compiled.rewards.size()) * sizeof(float)});
        done("rewards.npy", f);
    }
    {
        OutputFile f(job.out / "valid.npy");
        f.write(engine::npy_header(compiled.valid));
        f.write({reinterpret_cast<const char*>(compiled.valid.data()),
                 static_cast<std::size_t>(compiled.valid.size())});
        done("valid.npy", f);
    }
    {
        // states.csv, policy.csv and policy.json in one pass over the situations, row by row.
        OutputFile states(job.out / "states.csv");
        OutputFile policy_csv(job.out / "policy.csv");
        OutputFile policy(job.out / "policy.json");
        std::vector<std::string> header{"state"};
        for (std::size_t i = 0; i < schema.size(); ++i)
            header.push_back(schema.attribute(i).name);
        header.push_back("phase");
        states.write(csv_line(header));
        policy_csv.write(csv_line({"state", "action", "q", "ties"}));
        // The bytes of json::array(items).dump(2): each item's own dump(2) indented once more.
        policy.write("[");
        std::string item;
        for (std::uint64_t sit = 0; sit < space.situations(); ++sit) {
            const Situation s = space.situation(sit);
            std::vector<std::vector<std::size_t>> best;
            for (std::size_t p = 0; p < activity.phases.size(); ++p) {
                const std::uint64_t st = space.state(sit, p);
                std::vector<std::string> row{std::to_string(st)};
                for (std::size_t i = 0; i < schema.size(); ++i)
                    row.push_back(schema.attribute(i).values[s[i]]);
                row.push_back(activity.phases[p].name);
                states.write(csv_line(row));
                best.push_back(engine::best_actions(mdp, solution, st));
                const std::int64_t c = solution.policy[st];
                std::string ties;
                for (const std::size_t a : best.back())
                    ties += (ties.empty() ? "" : "|") + activity.actions[a].name;
                char q[32];
                std::snprintf(q, sizeof q, "%.6g",
                              c >= 0 ? engine::choice_value(mdp, solution, c) : 0.0);
                policy_csv.write(csv_line(
                    {std::to_string(st),
                     c >= 0 ? activity.actions[mdp.choice_action[static_cast<std::size_t>(c)]].name
                            : "",
                     c >= 0 ? q : "", best.back().size() > 1 ? ties : ""}));
            }
            item.assign(sit == 0 ? "\n  " : ",\n  ");
            for (const char ch : policy_json(schema, s, best).dump(2))
                item += ch == '\n' ? std::string_view("\n  ") : std::string_view(&ch, 1);
            policy.write(item);
        }
        policy.write(space.situations() == 0 ? "]\n" : "\n]\n");
        std::vector<std::string> final_row{std::to_string(space.final_state())};
        for (std::size_t i = 0; i < schema.size(); ++i)
            final_row.push_back("");
        final_row.push_back("final");
        states.write(csv_line(final_row));
        done("states.csv", states);
        OutputFile actions(job.out / "actions.csv");
        actions.write(csv_line({"action", "name", "phase"}));
        for (std::size_t a = 0; a < activity.actions.size(); ++a)
            actions.write(csv_line({std::to_string(a), activity.actions[a].name,
                                    activity.phases[activity.actions[a].phase].name}));
        done("actions.csv", actions);
        done("policy.csv", policy_csv);
        done("policy.json", policy);
    }
    // The renames above are made durable before the manifest vouches for them, then its own.
    ::fsync(lock.fd());
    json manifest = inputs;
    manifest["outputs"] = written;
    OutputFile m(job.out / manifest_name);
    m.write(manifest.dump(2) + "\n");
    m.commit();
    ::fsync(lock.fd());
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(
        std::chrono::steady_clock::now() - started);
    job.outcome = "compiled: " + std::to_string(space.states()) + " states x " +
                  std::to_string(activity.actions.size()) + " actions in " +
                  std::to_string(ms.count()) + " ms";
}

// The jobs of --each: one per entry named *.rules, in name order; an entry that cannot be
// compiled (an unsafe name, not a regular file, a link leaving the folder) is a refused job,
// reported in its place.
std::vector<Job> each_jobs(const Options& o, const fs::path& each_real) {
    std::vector<std::string> names;
    std::error_code error;
    for (const auto& e : fs::directory_iterator(o.each, error)) {
        const std::string file = e.path().filename().string();
        if (file.ends_with(".rules")) names.push_back(file);
    }
    if (error) throw IoError(o.each + ": cannot list: " + error.message());
    std::sort(names.begin(), names.end());
    if (names.empty()) throw UsageError(o.each + ": no .rules file to compile");
    std::vector<Job> jobs;
    for (const auto& file : names) {
        Job job;
        const fs::path entry = fs::path(o.each) / file;
        const std::string stem = file.substr(0, file.size() - 6);
        std::string why = unsafe_name(stem);
        if (why.empty()) why = not_a_rule_file(entry, each_real, o.each);
        if (!why.empty()) {
            job.name = printable(entry.string());
            job.outcome = "skipped: " + why;
            job.failed = job.refused = true;
        } else {
            job.name = stem;
            job.shared = o.rules;
            job.own = entry.string();
            job.out = fs::path(o.out) / stem;
        }
        jobs.push_back(std::move(job));
    }
    return jobs;
}

int run_compile(const Options& o) {
    if (o.each.empty() && o.rules.empty()) throw UsageError("give rule files, or --each DIR");
    if (o.out.empty()) throw UsageError("-o: give an output folder");
    // The output folder first: a wrong one is reported before any work is done.
    const fs::path out = folder_path(o.out);
    prepare_folder(out, false);
    fs::path each_real;
    if (!o.each.empty()) {
        std::error_code error;
        each_real = fs::canonical(o.each, error);
        if (error) throw IoError(o.each + ": " + error.message());
        if (!fs::is_directory(each_real)) throw IoError(o.each + ": not a folder");
    }
    // The domain checked once here, so that its errors are reported once; each job reads it
    // again under its lock.
    Diagnostics diagnostics;
    if (!load_domain(o.domain, diagnostics)) {
        print(diagnostics);
        return input_error;
    }
    std::vector<Job> jobs;
    if (o.each.empty()) {
        Job job;
        job.name = out.filename().string();
        job.shared = o.rules;
        job.out = out;
        jobs.push_back(std::move(job));
    } else {
        jobs = each_jobs(o, each_real);
    }
    OutputFile::read_umask();
    Progress progress("compile", "rule bases", jobs.size());
    std::atomic<std::size_t> next{0};
    std::mutex lock;
    std::exception_ptr failure;
    auto worker = [&] {
        for (std::size_t i; (i = next++) < jobs.size();) {
            Job& job = jobs[i];
            // An I/O failure is this rule base's alone: it is reported in its place in the
            // report, and at once on stderr as any exit 3 is.
            auto io_failure = [&](const std::string& what) {
                job.failed = job.io_failed = true;
                job.outcome = "failed: " + what;
                std::fprintf(stderr, "rapport: error: %s\n", printable(what).c_str());
            };
            if (!job.refused) try {
                    compile_one(o, each_real, job);
                } catch (const IoError& e) {
                    io_failure(e.what());
                } catch (const fs::filesystem_error& e) {
                    io_failure(e.what());
                } catch (const std::bad_alloc&) {
                    io_failure("out of memory");
                } catch (...) {
                    std::lock_guard guard(lock);
                    if (!failure) failure = std::current_exception();
                }
            std::lock_guard guard(lock);
            progress.tick();
        }
    };
    std::vector<std::thread> threads;
    for (unsigned t = 1; t < std::min<std::size_t>(o.jobs, jobs.size()); ++t)
        threads.emplace_back(worker);
    worker();
    for (auto& t : threads)
        t.join();
    progress.done();
    if (failure) std::rethrow_exception(failure);
    bool failed = false, io_failed = false;
    for (const auto& job : jobs) {
        print(job.diagnostics);
        std::printf("%s: %s\n", printable(job.name).c_str(), job.outcome.c_str());
        failed = failed || job.failed;
        io_failed = io_failed || job.io_failed;
    }
    return io_failed ? io_error : failed ? input_error : success;
}

} // namespace

void add_compile(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("compile", "Compile rule bases to reward tables and solved policies");
    auto o = std::make_shared<Options>();
    cmd->add_option("--domain", o->domain, "The domain file")->required();
    cmd->add_option("rules", o->rules,
                    "Rule files forming one rule base (with --each: shared by every rule base)");
    cmd->add_option("-o,--out", o->out, "Output folder")->required();
    cmd->add_option(
        "--each", o->each,
        "Compile every .rules file of this folder as its own rule base, into OUT/NAME/");
    // One thread per job: the bound keeps a typo from trying to start millions of threads.
    cmd->add_option("-j,--jobs", o->jobs, "Rule bases compiled in parallel")
        ->capture_default_str()
        ->check(whole_number(1, 256));
    cmd->add_option("--combine", o->combine,
                    "specific (the most specific reward rule decides) or sum")
        ->capture_default_str()
        ->check(CLI::IsMember({"specific", "sum"}));
    cmd->add_option("--discount", o->discount, "The MDP's discount factor")
        ->capture_default_str()
        ->check(real_number(0, 1));
    cmd->add_option("--user", o->user,
                    "Compile for this user: their 'for user' rules apply (default: the group's "
                    "rules only)")
        ->check(user_id_check());
    cmd->footer(
        "Writes rewards.npy (float32, states x actions), valid.npy (bool), states.csv, "
        "actions.csv, policy.csv, policy.json and manifest.json (the hashes of the inputs and "
        "outputs) per rule base. A rule base whose inputs and outputs match its manifest is "
        "skipped; the manifest is written last, so an interrupted compilation is redone. Two "
        "compiles into one folder take turns. With --each, NAME is the file name without .rules; "
        "a name that is empty or starts with '.', an entry that is not a regular file, and a link "
        "leaving the folder are reported and skipped.");
    cmd->callback([o, &exit_code] { exit_code = run_compile(*o); });
}

} // namespace rapport::cli
