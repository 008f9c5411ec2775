// `rapport simulate`: the paper's experiment (§VII, docs/architecture.md#the-simulator) as a
// command anyone can rerun.
#include "apps/cli.hpp"
#include "apps/progress.hpp"

#include "engine/simulator.hpp"
#include "grammar/file_io.hpp"
#include "grammar/printer.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "rules/error.hpp"
#include "rules/printable.hpp"
#include "service/client.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <malloc.h>
#include <map>
#include <memory>
#include <set>
#include <spawn.h>
#include <string_view>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

namespace rapport::cli {

namespace {

namespace fs = std::filesystem;

// The largest --traces (and --block, --replan-every) and --seeds (README, "Limits"). The direct
// learner keeps a rule per situation and action it was answered on, about 1.2 KB a trace on a
// large domain (1.2 GB at the bound), and a direct run of 10^6 traces on the bundled example
// takes about 20 minutes.
constexpr std::uint64_t max_traces = 1'000'000;
constexpr std::uint64_t max_population = 1'000'000; // users of --population
constexpr std::uint64_t max_seeds = 10'000;

struct Options {
    std::string domain, users, algorithm = "all", csv, per_user_csv, inferred_csv, plot,
                               plot_script, kb, rules_out, via;
    std::string explore = "greedy";
    std::vector<std::string> follow; // rule files of a fixed rule base
    bool algorithm_given = false;
    engine::SimulationOptions sim;
    std::size_t seeds = 1;
    bool block_given = false; // --block on the command line, not its default
};

// "all" (the paper's two and the oracle), or a comma-separated list.
std::vector<learn::Method> algorithms_of(const std::string& names) {
    if (names == "all")
        return {learn::Method::direct, learn::Method::generalised, learn::Method::oracle};
    std::vector<learn::Method> out;
    std::size_t at = 0;
    while (at <= names.size()) {
        std::size_t end = names.find(',', at);
        if (end == std::string::npos) end = names.size();
        const std::string name = names.substr(at, end - at);
        const auto a = learn::method_named(name);
        if (!a)
            throw UsageError(
                "--algorithm: expected direct, generalised, oracle, robust, omniscient, "
                "oracle-exceptions, a comma-separated list of them, or all; found '" +
                name + "'");
        out.push_back(*a);
        at = end + 1;
    }
    return out;
}

double percent(std::size_t part, std::size_t whole) {
    return whole == 0 ? 0 : 100.0 * part / whole;
}

std::string fixed1(double x) {
    char b[32];
    std::snprintf(b, sizeof b, "%.1f", x);
    return b;
}

std::string converged_text(const std::optional<std::size_t>& c) {
    if (!c) return "not yet";
    return *c == 0 ? "from the start" : "after " + std::to_string(*c);
}

void print_table(const std::vector<engine::SimulationResult>& results) {
    auto line = [](std::string s) {
        while (!s.empty() && s.back() == ' ')
            s.pop_back();
        std::printf("%s\n", s.c_str());
    };
    char cell[96];
    std::string head = "        ", sub = "  traces";
    for (const auto& r : results) {
        std::snprintf(cell, sizeof cell, "  %-23s", learn::method_name(r.method));
        head += cell;
        sub += "   negative    positive";
    }
    line(head);
    line(sub);
    for (std::size_t b = 0; b < results.front().blocks.size(); ++b) {
        std::snprintf(cell, sizeof cell, "%8zu", results.front().blocks[b].block_end);
        std::string row = cell;
        for (const auto& r : results) {
            const auto& f = r.blocks[b];
            std::snprintf(cell, sizeof cell, "  %8s%% %5zu / %-4zu",
                          fixed1(percent(f.negative_actions, f.actions)).c_str(), f.positive_traces,
                          f.traces);
            row += cell;
        }
        line(row);
    }
    std::string last = " no neg.";
    for (const auto& r : results) {
        std::snprintf(cell, sizeof cell, "  %-23s", converged_text(r.converged_after).c_str());
        last += cell;
    }
    line(last);
}

// One CSV row per block; `seed` is the seed column of a --seeds run, empty for a single run
// (whose columns stay as they always were).
std::string csv_rows(learn::Method method, const std::string& seed,
                     const std::vector<engine::BlockFigures>& blocks) {
    std::string out;
    for (const auto& f : blocks) {
        char pct[32];
        std::snprintf(pct, sizeof pct, "%.2f", percent(f.negative_actions, f.actions));
        out += std::string(learn::method_name(method)) + "," + (seed.empty() ? "" : seed + ",") +
               std::to_string(f.block_end) + "," + std::to_string(f.traces) + "," +
               std::to_string(f.actions) + "," + std::to_string(f.negative_actions) + "," + pct +
               "," + std::to_string(f.positive_traces) + "\n";
    }
    return out;
}

const char* const csv_columns = "block_end,traces,actions,negative_actions,negative_pct,"
                                "positive_traces\n";

std::string csv_of(const std::vector<engine::SimulationResult>& results) {
    std::string out = std::string("algorithm,") + csv_columns;
    for (const auto& r : results)
        out += csv_rows(r.method, "", r.blocks);
    return out;
}

// --per-user-csv: one row per algorithm, user and trace, counted from the trace as the simulator
// counts its blocks (an action is a robot obsel, a negative one is answered by the domain's
// lowest feedback), so that nothing of the engine grows with the traces.
class PerUserRows {
public:
    PerUserRows(const Domain& domain, const RuleBase& users, bool seed_column)
        : text_(std::string("algorithm,") + (seed_column ? "seed," : "") +
                "user,exceptional,user_trace,actions,negative_actions\n") {
        std::size_t no = 0; // the first of the lowest, as the simulator picks it
        for (std::size_t f = 0; f < domain.feedback.size(); ++f)
            if (domain.feedback[f].value < domain.feedback[no].value) no = f;
        if (!domain.feedback.empty()) no_ = domain.feedback[no].name;
        for (const auto& s : users.statements)
            if (s.kind == StatementKind::like && !s.user.empty()) exceptional_.insert(s.user);
    }
    // A run begins: each user's traces are counted from 1 again.
    void start(learn::Method method, const std::string& seed) {
        prefix_ = std::string(learn::method_name(method)) + "," + (seed.empty() ? "" : seed + ",");
        seen_.clear();
    }
    void add(const Trace& trace) {
        std::size_t actions = 0, negative = 0;
        for (const auto& obsel : trace.obsels) {
            actions += obsel.kind == ObselKind::robot;
            negative += obsel.kind == ObselKind::user && obsel.feedback == no_;
        }
        text_ += prefix_ + trace.user + "," + (exceptional_.contains(trace.user) ? "1" : "0") +
                 "," + std::to_string(++seen_[trace.user]) + "," + std::to_string(actions) + "," +
                 std::to_string(negative) + "\n";
    }
    const std::string& text() const { return text_; }

private:
    std::string text_, prefix_, no_;
    std::set<std::string, std::less<>> exceptional_;
    std::map<std::string, std::size_t, std::less<>> seen_;
};

// --inferred-csv: after each trace of a user with hidden profile values, one row per hidden
// value: the true one, the robot's likeliest and its probability.
const char* const inferred_columns = "user,user_trace,attribute,value,inferred,probability\n";

std::string inferred_rows(learn::Method method, const std::string& seed,
                          const std::vector<engine::HiddenInference>& inferred,
                          const Schema& schema) {
    std::string out;
    for (const auto& i : inferred) {
        const Attribute& a = schema.attribute(i.attribute);
        char p[32];
        std::snprintf(p, sizeof p, "%.4f", i.probability);
        out += std::string(learn::method_name(method)) + "," + (seed.empty() ? "" : seed + ",") +
               i.user + "," + std::to_string(i.user_trace) + "," + a.name + "," +
               a.values[i.truth] + "," + a.values[i.likeliest] + "," + p + "\n";
    }
    return out;
}

// A string in gnuplot's single quotes: a quote inside is written twice, and a line break, which
// would end the command, becomes a space. Nothing else is special there.
std::string gnuplot_quoted(std::string_view text) {
    std::string out = "'";
    for (const char c : text)
        out += c == '\''                ? std::string("''")
               : c == '\n' || c == '\r' ? std::string(" ")
                                        : std::string(1, c);
    return out + "'";
}

// A text gnuplot shows as given: quoted, and `noenhanced`, or enhanced text would read `_` as
// a subscript and `^`, `{`, `@`, `&`, `~` as markup ("video_projection" as "videoₚrojection").
// The terminal is noenhanced too; this keeps each name literal whatever the terminal says.
std::string gnuplot_literal(std::string_view text) {
    return gnuplot_quoted(text) + " noenhanced";
}

// The value at `p` (0 to 1) of sorted values, interpolated between the two nearest (numpy's
// default): p = 0.5 is the median.
double quantile(const std::vector<double>& sorted, double p) {
    const double at = p * static_cast<double>(sorted.size() - 1);
    const auto below = static_cast<std::size_t>(at);
    if (below + 1 >= sorted.size()) return sorted.back();
    return sorted[below] + (at - static_cast<double>(below)) * (sorted[below + 1] - sorted[below]);
}

// One algorithm's curve: per block, the negative share (%) and the positive traces; over
// several seeds their medians, with the quartiles for the band.
struct CurvePoint {
    std::size_t block_end = 0;
    double negative = 0, negative_q1 = 0, negative_q3 = 0;
    double positive = 0, positive_q1 = 0, positive_q3 = 0;
};
struct Curve {
    learn::Method method = learn::Method::direct;
    std::vector<CurvePoint> points;
};

Curve curve_of(const engine::SimulationResult& r) {
    Curve c{r.method, {}};
    for (const auto& f : r.blocks) {
        const double neg = percent(f.negative_actions, f.actions);
        const auto pos = static_cast<double>(f.positive_traces);
        c.points.push_back({f.block_end, neg, neg, neg, pos, pos, pos});
    }
    return c;
}

// The median and quartiles, block by block, of one algorithm's runs (every seed has the same
// blocks: the same --traces and --block).
Curve median_curve(learn::Method method,
                   const std::vector<std::vector<engine::BlockFigures>>& runs) {
    Curve c{method, {}};
    for (std::size_t b = 0; b < runs.front().size(); ++b) {
        std::vector<double> neg, pos;
        for (const auto& blocks : runs) {
            neg.push_back(percent(blocks[b].negative_actions, blocks[b].actions));
            pos.push_back(static_cast<double>(blocks[b].positive_traces));
        }
        std::sort(neg.begin(), neg.end());
        std::sort(pos.begin(), pos.end());
        c.points.push_back({runs.front()[b].block_end, quantile(neg, 0.5), quantile(neg, 0.25),
                            quantile(neg, 0.75), quantile(pos, 0.5), quantile(pos, 0.25),
                            quantile(pos, 0.75)});
    }
    return c;
}

// Each algorithm keeps its colour from figure to figure, every one dark enough to read on white.
const char* colour_of(learn::Method method) {
    switch (method) {
    case learn::Method::direct:
        return "#9400d3"; // violet
    case learn::Method::generalised:
        return "#009e73"; // green
    case learn::Method::oracle:
        return "#0072b2"; // blue
    case learn::Method::robust:
        return "#d55e00"; // vermilion
    case learn::Method::omniscient:
        return "#404040"; // dark grey
    case learn::Method::oracle_exceptions:
        return "#56b4e9"; // sky blue, beside the oracle's
    }
    return "#000000";
}

// The script of the two curves of the paper's Fig. 4: with `bands`, the median curves over
// seeds, each over its interquartile band. It names no file: gnuplot writes the image to its
// standard output (`set output` without a name). The ranges are given, not autoscaled: a
// single block (--traces 100) would otherwise make gnuplot warn of an empty x range.
std::string plot_script(const std::vector<Curve>& curves, bool png, const std::string& title,
                        std::size_t block, bool bands) {
    std::string script = png ? "set terminal pngcairo size 900,700 font ',10' noenhanced\n"
                             : "set terminal svg size 900,700 font 'sans,11' noenhanced\n";
    script += "set output\nset multiplot layout 2,1 title " + gnuplot_literal(title) +
              "\nset grid\nset key outside right\n";
    std::size_t last = 0;
    double highest = 0;
    for (const auto& c : curves) {
        script += std::string("$") + learn::method_name(c.method) + " << EOD\n";
        for (const auto& p : c.points) {
            last = std::max(last, p.block_end);
            highest = std::max(highest, bands ? p.negative_q3 : p.negative);
            script += std::to_string(p.block_end) + " " + fixed1(p.negative) + " " +
                      (bands ? fixed1(p.negative_q1) + " " + fixed1(p.negative_q3) + " " : "") +
                      fixed1(p.positive) +
                      (bands ? " " + fixed1(p.positive_q1) + " " + fixed1(p.positive_q3) : "") +
                      "\n";
        }
        script += "EOD\n";
    }
    script += "set xrange [0:" + std::to_string(last) + "]\n";
    // Columns: x, the figure, and with bands its quartiles; `first` is the figure's column.
    auto plot = [&](int first) {
        std::string s = "plot ";
        for (std::size_t i = 0; i < curves.size(); ++i) {
            const std::string data = std::string("$") + learn::method_name(curves[i].method);
            const std::string colour = std::string(" lc rgb '") + colour_of(curves[i].method) + "'";
            if (i) s += ", \\\n     ";
            if (bands)
                s += data + " using 1:" + std::to_string(first + 1) + ":" +
                     std::to_string(first + 2) +
                     " with filledcurves fs transparent solid 0.2 noborder" + colour +
                     " notitle, \\\n     ";
            s += data + " using 1:" + std::to_string(first) +
                 " with linespoints lw 1.5 pt 7 ps 0.6" + colour + " title " +
                 gnuplot_literal(learn::method_name(curves[i].method));
        }
        return s + "\n";
    };
    // The share up to the next multiple of 10 above the highest (at least 10%): a run without
    // any negative action still has a y range. Each range reaches a little past 0% and past a
    // whole block, so that a curve at either end is not drawn over the frame.
    const int top = std::max(10, static_cast<int>(std::ceil(highest / 10)) * 10);
    script += "set ylabel 'negative actions (%)'\nset yrange [" + fixed1(-top / 50.0) + ":" +
              std::to_string(top) + "]\n" + plot(2);
    script += "set xlabel 'traces'\nset ylabel 'positive traces per block'\nset yrange [" +
              fixed1(-static_cast<double>(block) / 50) + ":" + fixed1(block * 1.02) + "]\n" +
              plot(bands ? 5 : 3);
    script += "unset multiplot\n";
    return script;
}

// An anonymous file in memory, for one of gnuplot's standard streams: no path, so neither the
// user's file name nor TMPDIR ever reaches a script or a shell, and nothing is left behind.
class MemoryFile {
public:
    explicit MemoryFile(const char* name)
        : fd_(::memfd_create(name, MFD_CLOEXEC)) {
        if (fd_ < 0)
            throw IoError(std::string("--plot: cannot create an in-memory file for gnuplot: ") +
                          std::strerror(errno));
    }
    MemoryFile(const MemoryFile&) = delete;
    MemoryFile& operator=(const MemoryFile&) = delete;
    ~MemoryFile() { ::close(fd_); }
    int fd() const { return fd_; }

    void write(std::string_view bytes) {
        while (!bytes.empty()) {
            const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
            if (n < 0 && errno == EINTR) continue;
            if (n < 0) fail("cannot write gnuplot's script");
            bytes.remove_prefix(static_cast<std::size_t>(n));
        }
        if (::lseek(fd_, 0, SEEK_SET) != 0) fail("cannot rewind gnuplot's script");
    }

    std::string read() const {
        std::string out;
        char buffer[1 << 16];
        if (::lseek(fd_, 0, SEEK_SET) != 0) fail("cannot read what gnuplot wrote");
        for (;;) {
            const ssize_t n = ::read(fd_, buffer, sizeof buffer);
            if (n < 0 && errno == EINTR) continue;
            if (n < 0) fail("cannot read what gnuplot wrote");
            if (n == 0) return out;
            out.append(buffer, static_cast<std::size_t>(n));
        }
    }

private:
    [[noreturn]] static void fail(const char* what) {
        throw IoError(std::string("--plot: ") + what + ": " + std::strerror(errno));
    }
    int fd_;
};

// Whether `program` is an executable file in one of PATH's folders (as posix_spawnp looks).
bool on_path(const std::string& program) {
    const char* path = std::getenv("PATH");
    const std::string folders = path ? path : "/bin:/usr/bin";
    for (std::size_t at = 0; at <= folders.size();) {
        std::size_t end = folders.find(':', at);
        if (end == std::string::npos) end = folders.size();
        const std::string folder = end == at ? "." : folders.substr(at, end - at);
        std::error_code error;
        const fs::path candidate = fs::path(folder) / program;
        if (fs::is_regular_file(candidate, error) && ::access(candidate.c_str(), X_OK) == 0)
            return true;
        at = end + 1;
    }
    return false;
}

const char* const gnuplot_missing = "gnuplot is not installed or not on PATH (scripts/setup "
                                    "installs it)";

// Runs gnuplot on the script without a shell (argv is just "gnuplot"): the script on its
// standard input, the image from its standard output. Returns the image's bytes; when gnuplot
// fails, says so on stderr with what gnuplot said below it (its own stdout, a partial image, is
// not shown), and returns nullopt.
std::optional<std::string> run_gnuplot(const std::string& script, const std::string& path) {
    MemoryFile in("rapport-plot-script"), out("rapport-plot-image"), err("rapport-plot-messages");
    in.write(script);
    posix_spawn_file_actions_t actions;
    ::posix_spawn_file_actions_init(&actions);
    ::posix_spawn_file_actions_adddup2(&actions, in.fd(), STDIN_FILENO);
    ::posix_spawn_file_actions_adddup2(&actions, out.fd(), STDOUT_FILENO);
    ::posix_spawn_file_actions_adddup2(&actions, err.fd(), STDERR_FILENO);
    char program[] = "gnuplot";
    char* argv[] = {program, nullptr};
    pid_t pid = 0;
    const int spawned = ::posix_spawnp(&pid, program, &actions, nullptr, argv, environ);
    ::posix_spawn_file_actions_destroy(&actions);
    if (spawned == ENOENT) throw IoError(path + ": " + gnuplot_missing);
    if (spawned != 0) throw IoError(path + ": cannot start gnuplot: " + std::strerror(spawned));
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0)
        if (errno != EINTR)
            throw IoError(path + ": cannot wait for gnuplot: " + std::strerror(errno));
    std::string image = out.read();
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0 && !image.empty()) return image;
    const std::string how =
        WIFEXITED(status) && WEXITSTATUS(status) != 0
            ? "exit status " + std::to_string(WEXITSTATUS(status))
        : WIFSIGNALED(status) ? std::string("killed by signal ") + std::to_string(WTERMSIG(status))
                              : std::string("it wrote no image");
    // What it said, indented under our message (its first 4 KiB: enough for any error).
    const std::string said = err.read().substr(0, 4096);
    std::fprintf(stderr, "rapport: error: %s: gnuplot failed (%s); nothing was written%s\n",
                 printable(path).c_str(), how.c_str(), said.empty() ? "" : "; gnuplot said:");
    for (std::size_t at = 0; at < said.size();) {
        std::size_t end = said.find('\n', at);
        if (end == std::string::npos) end = said.size();
        if (end > at) std::fprintf(stderr, "  %s\n", printable(said.substr(at, end - at)).c_str());
        at = end + 1;
    }
    return std::nullopt;
}

// What --plot, --csv and --rules-out will need at the end, checked before the simulation runs
// so that a wrong name costs nothing: the folder a file goes into must exist and be writable,
// and no folder may stand where a file goes. (A full disk can still fail at the end.)
void check_output_file(const char* option, const std::string& path) {
    if (path == "-") return; // standard output
    std::error_code error;
    const auto status = fs::status(path, error);
    if (fs::is_directory(status))
        throw IoError(path + ": is a folder; " + option + " takes a file name");
    // A device or a pipe (/dev/null): how to write it is write_file_atomically's business, and
    // its folder says nothing.
    if (fs::exists(status) && !fs::is_regular_file(status)) return;
    // A link is followed: its target is replaced, beside the target.
    fs::path file = path;
    if (fs::is_symlink(fs::symlink_status(file, error))) {
        if (!fs::exists(status))
            throw IoError(path + ": a link to " + fs::read_symlink(file, error).string() +
                          ", which does not exist; give an existing file or a new name");
        file = fs::canonical(file, error);
    }
    const fs::path parent = file.has_parent_path() ? file.parent_path() : fs::path(".");
    if (!fs::is_directory(parent, error))
        throw IoError(path + ": the folder " + parent.string() +
                      (fs::exists(parent, error) ? " is not a folder" : " does not exist"));
    if (::access(parent.c_str(), W_OK | X_OK) != 0)
        throw IoError(path + ": cannot write into the folder " + parent.string() + ": " +
                      std::strerror(errno));
}

void check_output_folder(const char* option, const std::string& path) {
    std::error_code error;
    fs::path folder = path;
    if (fs::is_symlink(fs::symlink_status(folder, error)) && !fs::exists(folder, error))
        throw IoError(path + ": a link to " + fs::read_symlink(folder, error).string() +
                      ", which does not exist; give an existing folder or a new name");
    // ensure_folder makes the missing folders: the nearest existing one must take them.
    while (!fs::exists(folder, error) && folder.has_parent_path() && folder.parent_path() != folder)
        folder = folder.parent_path();
    if (!fs::exists(folder, error)) folder = ".";
    if (!fs::is_directory(folder, error))
        throw IoError(folder == fs::path(path)
                          ? path + ": is a file; " + option + " takes a folder"
                          : path + ": cannot create it: " + folder.string() + " is a file");
    if (::access(folder.c_str(), W_OK | X_OK) != 0)
        throw IoError(path + ": cannot write into the folder " + folder.string() + ": " +
                      std::strerror(errno));
}

struct SeedSummary {
    double first_negative_pct = 0;
    double first_positive = 0;
    std::optional<std::size_t> converged;
};

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

// The important attributes learned versus the true ones, action by action. The direct learner
// marks no attribute important and the omniscient robot learns nothing: for them there is no
// table (every row would differ).
std::string important_report(learn::Method method, const RuleBase& learned, const RuleBase& truth,
                             const Schema& schema) {
    if (method == learn::Method::direct)
        return "learns no important attributes (the generalised and robust learners do)\n";
    if (method == learn::Method::omniscient)
        return "learns no important attributes (it is told the users' likes)\n";
    const auto& actions = schema.activity().actions;
    auto of = [](const RuleBase& r, std::size_t a) {
        for (const auto& s : r.statements)
            if (s.kind == StatementKind::important && s.action == a) return s.attributes;
        return std::vector<std::size_t>{};
    };
    auto names = [&](const std::vector<std::size_t>& xs) {
        std::string s;
        for (const auto x : xs)
            s += (s.empty() ? "" : ", ") + schema.attribute(x).name;
        return s.empty() ? std::string("-") : s;
    };
    struct Row {
        std::string action, learned, truth;
        bool exact;
    };
    std::vector<Row> rows;
    // The columns as wide as before at least, wider when a cell needs it: two spaces between
    // columns always (names are ASCII, so bytes are columns).
    std::size_t action_width = 27, learned_width = 21;
    for (std::size_t a = 0; a < actions.size(); ++a) {
        const auto l = of(learned, a), t = of(truth, a);
        rows.push_back({actions[a].name, names(l), names(t), l == t});
        action_width = std::max(action_width, rows.back().action.size());
        learned_width = std::max(learned_width, rows.back().learned.size());
    }
    auto padded = [](std::string text, std::size_t width) {
        text.resize(width + 2, ' ');
        return text;
    };
    std::string out =
        "  " + padded("action", action_width) + padded("learned", learned_width) + "true\n";
    std::size_t exact = 0;
    for (const auto& r : rows) {
        exact += r.exact;
        out += "  " + padded(r.action, action_width) + padded(r.learned, learned_width) + r.truth +
               (r.exact ? "" : "  (differs)") + "\n";
    }
    return "important attributes (" + std::to_string(exact) + " of " +
           std::to_string(actions.size()) + " actions exact):\n" + out;
}

// The settings a plot is drawn with, in its title, so that two plots tell their runs apart.
std::string plot_title(const Options& o, const Schema& schema) {
    char noise[32];
    std::snprintf(noise, sizeof noise, "%g", o.sim.noise);
    std::string title = "Rapport: " + schema.activity().name + ", " + std::to_string(o.sim.traces) +
                        " traces, noise " + noise + ", re-plan every " +
                        std::to_string(o.sim.replan_every);
    if (o.sim.learn_dynamics) title += ", learned dynamics";
    if (o.sim.ignore_dynamics) title += ", dynamics ignored";
    if (o.seeds == 1) return title + ", seed " + std::to_string(o.sim.seed);
    return title + ", seeds " + std::to_string(o.sim.seed) + " to " +
           std::to_string(o.sim.seed + o.seeds - 1) + ": medians, quartiles shaded";
}

// --plot, --plot-script and --csv at the end of a run, and `also` (--rules-out). The plot is
// drawn first: when gnuplot fails, nothing has been written yet; the image is written last.
int write_outputs(const Options& o, const std::vector<Curve>& curves, const std::string& title,
                  bool bands, const std::string& csv, const std::optional<PerUserRows>& per_user,
                  const std::string& inferred, const std::function<void()>& also = {}) {
    const std::size_t block = o.sim.block;
    std::optional<std::string> image;
    if (!o.plot.empty()) {
        image =
            run_gnuplot(plot_script(curves, o.plot.ends_with(".png"), title, block, bands), o.plot);
        if (!image) return io_error;
    }
    // Without --plot, the script is for an SVG.
    if (!o.plot_script.empty())
        grammar::write_file_atomically(
            o.plot_script, plot_script(curves, o.plot.ends_with(".png"), title, block, bands));
    if (!o.csv.empty()) grammar::write_file_atomically(o.csv, csv);
    if (per_user) grammar::write_file_atomically(o.per_user_csv, per_user->text());
    if (!o.inferred_csv.empty()) grammar::write_file_atomically(o.inferred_csv, inferred);
    if (also) also();
    if (image) grammar::write_file_atomically(o.plot, *image);
    return success;
}

// What --via cannot do: the server learns with one algorithm of its own, plans with the
// domain's dynamics, and keeps the traces and the rules itself.
void refuse_for_via(const Options& o, const std::vector<learn::Method>& algorithms) {
    if (algorithms.size() != 1)
        throw UsageError("--via drives one server, which learns with one algorithm, and "
                         "--algorithm " +
                         o.algorithm + (o.algorithm == "all" ? " (the default)" : "") + " runs " +
                         std::to_string(algorithms.size()) +
                         ": name the server's (direct, generalised or robust)");
    if (!learn::algorithm_of(algorithms.front()))
        throw UsageError(std::string("--via: a server learns with direct, generalised or robust, "
                                     "not ") +
                         learn::method_name(algorithms.front()) +
                         " (a baseline of the simulator only): run it in process, without --via");
    const auto refused = [](const char* option, const char* why) {
        throw UsageError(std::string(option) + " cannot go with --via: " + why);
    };
    if (o.seeds > 1) refused("--seeds", "one server holds one run; give --seed for the run");
    if (!o.kb.empty())
        refused("--kb", "the server stores the traces in its own knowledge base (its --kb; "
                        "`rapport kb export` shows them)");
    if (!o.rules_out.empty())
        refused("--rules-out", "the server writes what it learns into its own rule file");
    if (o.sim.learn_dynamics)
        refused("--learn-dynamics", "the server plans with the domain's dynamics");
    if (o.sim.ignore_dynamics)
        refused("--ignore-dynamics", "the server plans with the domain's dynamics");
    if (o.sim.hide_profile > 0)
        refused("--hide-profile", "values are hidden from the in-process robot only (the "
                                  "beliefs --inferred-csv reports are not the server's)");
    if (o.sim.learn_true_profile)
        refused("--learn-true-profile", "the server learns from the traces as it gets them");
    if (o.sim.exceptions)
        refused("--exceptions", "the server's rule file says whether it learns exceptions (its "
                                "`learned by` line)");
}

// The server's settings against this simulation's: any difference would make its CSV differ
// from the in-process one, so each is refused, naming both values.
void check_server_settings(const nlohmann::json& s, const Options& o, learn::Method method,
                           const Schema& schema) {
    const std::string where = o.via + "/v1/settings";
    auto field = [&](const char* key) -> const nlohmann::json& {
        const auto it = s.find(key);
        if (it == s.end())
            throw service::ClientError("GET " + where + ": no '" + key +
                                       "' (is it a `rapport serve` of this version?)");
        return *it;
    };
    auto text = [&](const char* key) {
        const auto& v = field(key);
        if (!v.is_string())
            throw service::ClientError("GET " + where + ": '" + key + "' is not a string");
        return v.get<std::string>();
    };
    auto whole = [&](const char* key) {
        const auto& v = field(key);
        if (!v.is_number_unsigned())
            throw service::ClientError("GET " + where + ": '" + key + "' is not a whole number");
        return v.get<std::uint64_t>();
    };
    std::vector<std::string> differences;
    auto differ = [&](const std::string& what) { differences.push_back(what); };
    if (const auto a = text("activity"); a != schema.activity().name)
        differ("the server decides for activity '" + a + "', the simulation's is '" +
               schema.activity().name + "' (serve the same domain)");
    std::vector<std::string> phases;
    for (const auto& p : schema.activity().phases)
        phases.push_back(p.name);
    if (field("phases") != nlohmann::json(phases))
        differ("the server's phases are " + field("phases").dump() + ", the domain's " +
               nlohmann::json(phases).dump() + " (serve the same domain)");
    const std::string algorithm = learn::method_name(method);
    if (const auto a = text("algorithm"); a != algorithm)
        differ("the server learns with " + a + ", --algorithm is " + algorithm);
    if (!field("learning").is_boolean() || !field("learning").get<bool>())
        differ("the server does not learn (serve it with a learned rule file and --learn-every "
               "K), and the simulation learns");
    else if (const auto k = whole("learn_every"); k != o.sim.replan_every)
        differ("the server learns every " + std::to_string(k) +
               " traces (--learn-every), the simulation re-plans every " +
               std::to_string(o.sim.replan_every) + " (--replan-every)");
    if (const auto e = text("explore"); e != engine::exploration_name(o.sim.explore))
        differ("the server explores with " + e + ", --explore is " +
               engine::exploration_name(o.sim.explore));
    if (const auto seed = whole("seed"); seed != o.sim.seed)
        differ("the server's --seed is " + std::to_string(seed) + ", simulate's --seed is " +
               std::to_string(o.sim.seed));
    if (const auto t = text("ties"); t != "random")
        differ("the server breaks ties with '" + t +
               "', the simulation at random (serve with --ties random)");
    if (!field("answer_window").is_number() || field("answer_window").get<double>() != 0)
        differ("the server gives silence after " + field("answer_window").dump() +
               " s (--answer-window), the simulated users always answer: serve without it");
    if (const auto n = whole("statements"); n != 0)
        differ("the server decides with " + std::to_string(n) +
               " rule statements, the simulation starts from none (serve a new or empty learned "
               "rule file and no hand-written rules)");
    if (const auto n = whole("traces"); n != 0)
        differ("the server's knowledge base holds " + std::to_string(n) +
               " traces, the simulation starts from none (serve a new knowledge base)");
    if (differences.empty()) return;
    std::string message = "--via " + o.via +
                          ": the server's settings differ from this simulation's, so their "
                          "results would too:";
    for (const auto& d : differences)
        message += "\n  " + d;
    throw UsageError(message);
}

// Where simulated traces go with --kb: stored as ingest stores them, all in one transaction
// (committed by commit(), so that a failed run leaves none). Without --kb, nothing.
class TraceStore {
public:
    TraceStore(const std::string& path, const Domain& domain)
        : path_(path)
        , domain_(domain) {
        if (path.empty()) return;
        kb_ = std::make_unique<kb::KnowledgeBase>(path, kb::OpenMode::create, upgrade_notice(path));
        transaction_ = std::make_unique<kb::Transaction>(kb_->database());
    }

    // What simulate calls with each trace (empty without --kb).
    std::function<void(const Trace&)> recorder() {
        if (!kb_) return {};
        return [this](const Trace& t) {
            Trace copy = t;
            kb::canonicalize(copy, domain_);
            if (kb_->add_trace(copy, extract_feedback_rewards(copy, domain_), domain_) ==
                kb::AddOutcome::conflict)
                throw UsageError(path_ + ": already holds a different trace '" + t.id +
                                 "'; simulate into a new knowledge base");
        };
    }

    void commit() {
        if (transaction_) transaction_->commit();
    }

private:
    std::string path_;
    const Domain& domain_;
    std::unique_ptr<kb::KnowledgeBase> kb_;
    std::unique_ptr<kb::Transaction> transaction_;
};

int run_simulate(const Options& o) {
    // The robot re-plans after every trace, building and freeing a rule base and its tables
    // each time; by default glibc gives the freed top of the heap back to the kernel at once and
    // faults it in again on the next trace (the README job took 4.5 s instead of 0.8 s).
    ::mallopt(M_TRIM_THRESHOLD, 256 << 20);
    ::mallopt(M_MMAP_THRESHOLD, 32 << 20); // and the tables from the heap, not fresh mappings
    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    const auto users = domain ? load_rules(o.users, *domain, diagnostics) : std::nullopt;
    print(diagnostics);
    if (!users) return input_error;
    const auto algorithms = algorithms_of(o.algorithm);
    // The ranges of the numbers were checked when the command line was parsed.
    if (o.block_given && o.sim.block > o.sim.traces)
        throw UsageError("--block " + std::to_string(o.sim.block) + " is more than --traces " +
                         std::to_string(o.sim.traces) + ": a block is at most the whole run");
    if (o.seeds - 1 > std::numeric_limits<std::uint64_t>::max() - o.sim.seed)
        throw UsageError("--seed " + std::to_string(o.sim.seed) + " with --seeds " +
                         std::to_string(o.seeds) + " passes the largest seed, 2^64 - 1");
    if (!o.kb.empty() && algorithms.size() != 1 && o.follow.empty())
        throw UsageError("--kb records the traces of one algorithm, and --algorithm " +
                         o.algorithm + (o.algorithm == "all" ? " (the default)" : "") + " runs " +
                         std::to_string(algorithms.size()) +
                         ": name one (for example --algorithm generalised)");
    // --csv and --plot take every seed; a knowledge base or a folder of rule files holds one run.
    if (o.seeds > 1 && !o.kb.empty())
        throw UsageError("--kb records the traces of one run, and --seeds " +
                         std::to_string(o.seeds) + " makes " + std::to_string(o.seeds) +
                         " runs: drop --seeds, or give --seed for the run to record");
    if (o.seeds > 1 && !o.rules_out.empty())
        throw UsageError("--rules-out writes the rules one run learned, and --seeds " +
                         std::to_string(o.seeds) + " makes " + std::to_string(o.seeds) +
                         " runs: drop --seeds, or give --seed for the run to keep");
    if (!o.via.empty()) refuse_for_via(o, algorithms);
    std::optional<RuleBase> follow;
    if (!o.follow.empty()) {
        const auto refuse = [](bool given, const std::string& option) {
            if (given)
                throw UsageError("--follow runs one fixed rule base, which learns nothing: " +
                                 option + " does not apply");
        };
        refuse(o.algorithm_given, "--algorithm");
        refuse(o.seeds > 1, "--seeds");
        refuse(!o.csv.empty(), "--csv");
        refuse(!o.per_user_csv.empty(), "--per-user-csv");
        refuse(!o.inferred_csv.empty(), "--inferred-csv");
        refuse(!o.plot.empty(), "--plot");
        refuse(!o.plot_script.empty(), "--plot-script");
        refuse(!o.rules_out.empty(), "--rules-out");
        refuse(o.sim.learn_dynamics, "--learn-dynamics");
        refuse(o.sim.exceptions, "--exceptions");
        refuse(o.sim.learn_true_profile, "--learn-true-profile");
        refuse(!o.via.empty(), "--via");
        follow = load_rule_base(o.follow, *domain, diagnostics);
        print(diagnostics);
        if (!follow) return input_error;
        if (follow->activity != users->activity)
            throw UsageError("--follow: the rules are for activity '" +
                             domain->activities[follow->activity].name + "', --users for '" +
                             domain->activities[users->activity].name + "'");
    }
    // Without a population each trace is a new user: there is no user to follow.
    if (!o.per_user_csv.empty() && o.sim.population == 0)
        throw UsageError("--per-user-csv writes one row per user of a population: give "
                         "--population N");
    if (!o.inferred_csv.empty() && o.sim.population == 0)
        throw UsageError("--inferred-csv follows each user of a population: give --population N");
    if (o.sim.learn_true_profile && o.sim.hide_profile == 0)
        throw UsageError("--learn-true-profile gives the learners the values --hide-profile hides: "
                         "give --hide-profile P above 0");
    if (!o.inferred_csv.empty() && o.sim.hide_profile == 0)
        throw UsageError("--inferred-csv writes what the robot inferred of hidden profile values: "
                         "give --hide-profile P above 0");
    const Schema schema(*domain, users->activity);
    // A decision with hidden values weighs every completion of them: the same bound as the robot.
    if (o.sim.hide_profile > 0) {
        std::size_t combinations = 1;
        for (std::size_t a = 0;
             a < schema.profile_size() && combinations <= engine::max_completions; ++a)
            combinations *= schema.cardinality(a);
        if (combinations > engine::max_completions)
            throw UsageError("--hide-profile: the profile's values have more than " +
                             std::to_string(engine::max_completions) +
                             " combinations, more than a decision weighs when they are hidden");
    }
    const bool has_likes =
        std::any_of(users->statements.begin(), users->statements.end(),
                    [](const Statement& s) { return s.kind == StatementKind::like; });
    if (!has_likes) throw UsageError(o.users + ": a simulated-user model needs `like` rules");
    // A user's own likes apply to a user of the population only: said, not silently ignored.
    for (const auto& s : users->statements) {
        if (s.user.empty()) continue;
        if (!engine::in_population(s.user, o.sim.population))
            std::fprintf(
                stderr,
                "rapport: warning: %s:%u: user '%s' is not simulated (%s): this like "
                "is never used\n",
                printable(s.origin.file).c_str(), s.origin.line, s.user.c_str(),
                o.sim.population == 0
                    ? "give --population N to simulate users u1..uN"
                    : ("the population is u1..u" + std::to_string(o.sim.population)).c_str());
    }
    // The robot re-plans on the whole MDP, so it needs the tables compile would write: the same
    // bound, said before anything is allocated (not a bad_alloc half-way).
    const engine::StateSpace space(schema);
    if (const std::uint64_t bytes = engine::table_bytes(space); bytes > engine::max_table_bytes) {
        std::fprintf(
            stderr,
            "rapport: error: %s: activity '%s' is too large to simulate (%s; the limit is 2 GiB, "
            "as for rapport compile); rapport policy --state and rapport explain answer single "
            "situations\n",
            printable(o.domain).c_str(), schema.activity().name.c_str(),
            space.countable() ? (std::to_string(space.states()) + " states x " +
                                 std::to_string(schema.activity().actions.size()) + " actions, " +
                                 std::to_string(bytes >> 20) + " MiB of tables")
                                    .c_str()
                              : "more than 2^64 states");
        return input_error;
    }
    // Outputs that could not be written at the end are refused now, before the simulation.
    if (!o.plot.empty()) {
        check_output_file("--plot", o.plot);
        if (!on_path("gnuplot")) throw IoError(o.plot + ": " + gnuplot_missing);
    }
    if (!o.plot_script.empty()) check_output_file("--plot-script", o.plot_script);
    if (!o.csv.empty()) check_output_file("--csv", o.csv);
    if (!o.per_user_csv.empty()) check_output_file("--per-user-csv", o.per_user_csv);
    if (!o.inferred_csv.empty()) check_output_file("--inferred-csv", o.inferred_csv);
    if (!o.rules_out.empty()) check_output_folder("--rules-out", o.rules_out);

    std::optional<PerUserRows> per_user; // --per-user-csv's rows, as the runs go
    // The server, reached and its settings checked before anything runs.
    std::unique_ptr<service::HttpRobot> remote;
    if (!o.via.empty()) {
        try {
            remote = std::make_unique<service::HttpRobot>(o.via, schema);
        } catch (const std::invalid_argument& e) {
            throw UsageError(std::string("--via: ") + e.what());
        }
        check_server_settings(remote->settings(), o, algorithms.front(), schema);
    }
    const auto started = std::chrono::steady_clock::now();
    Progress progress("simulate", "traces", o.sim.traces * algorithms.size() * o.seeds);
    std::printf(
        "simulate: %s, %zu traces, blocks of %zu, re-plan every %zu, noise %g, seed %llu%s%s\n\n",
        schema.activity().name.c_str(), o.sim.traces, o.sim.block, o.sim.replan_every, o.sim.noise,
        static_cast<unsigned long long>(o.sim.seed),
        o.seeds > 1 ? (" to " + std::to_string(o.sim.seed + o.seeds - 1)).c_str() : "",
        // Greedy, the paper's robot, is not named: its output stays as it always was.
        o.sim.explore.kind == engine::Exploration::Kind::greedy
            ? ""
            : (", explore " + engine::exploration_name(o.sim.explore)).c_str());

    if (follow) {
        engine::SimulationOptions sim = o.sim;
        sim.follow = &*follow;
        TraceStore store(o.kb, *domain);
        std::size_t done = 0;
        const auto r = engine::simulate(schema, *users, learn::Method::direct, sim,
                                        store.recorder(), [&](std::size_t t) {
                                            progress.tick(t - done);
                                            done = t;
                                        });
        progress.done();
        store.commit();
        std::size_t phases = 0, accepted = 0, actions = 0, negative = 0;
        double feedback = 0;
        for (const auto& b : r.blocks) {
            phases += b.phases;
            accepted += b.first_accepted;
            feedback += b.first_feedback;
            actions += b.actions;
            negative += b.negative_actions;
        }
        std::printf("follow: a fixed rule base, learning nothing\n"
                    "first proposals: %zu phases, %zu accepted: yes rate %.4f, mean feedback "
                    "%.4f\n"
                    "all proposals: %zu actions, %zu negative\n",
                    phases, accepted, phases ? static_cast<double>(accepted) / phases : 0.0,
                    phases ? feedback / phases : 0.0, actions, negative);
        std::fprintf(
            stderr, "simulate: %zu traces in %.2f s\n", o.sim.traces,
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
        return success;
    }

    if (o.seeds > 1) {
        std::printf("medians over %zu seeds  %-18s %-18s %-18s %s\n", o.seeds, "negative, block 1",
                    "positive, block 1", "no negative after", "negative actions per block, 3rd on");
        const RuleBase truth = learn::true_important_attributes(*users, schema);
        // Every seed's blocks, per algorithm, when --csv or a plot needs them.
        const bool keep = !o.csv.empty() || !o.plot.empty() || !o.plot_script.empty();
        std::function<void(const Trace&)> on_trace;
        if (!o.per_user_csv.empty()) {
            per_user.emplace(*domain, *users, true);
            on_trace = [&](const Trace& t) { per_user->add(t); };
        }
        std::vector<std::vector<std::vector<engine::BlockFigures>>> runs;
        std::string inferred = std::string("algorithm,seed,") + inferred_columns;
        for (const learn::Method a : algorithms) {
            if (keep) runs.emplace_back();
            std::vector<double> neg, pos, conv, later;
            std::size_t unconverged = 0, exact_sets = 0;
            for (std::size_t k = 0; k < o.seeds; ++k) {
                engine::SimulationOptions sim = o.sim;
                sim.seed = o.sim.seed + k;
                std::size_t done = 0;
                if (per_user) per_user->start(a, std::to_string(sim.seed));
                const auto r =
                    engine::simulate(schema, *users, a, sim, on_trace, [&](std::size_t t) {
                        progress.tick(t - done);
                        done = t;
                    });
                if (keep) runs.back().push_back(r.blocks);
                inferred += inferred_rows(a, std::to_string(sim.seed), r.inferred, schema);
                const auto& b = r.blocks.front();
                neg.push_back(percent(b.negative_actions, b.actions));
                std::size_t later_negative = 0, later_blocks = 0;
                for (std::size_t k = 2; k < r.blocks.size(); ++k, ++later_blocks)
                    later_negative += r.blocks[k].negative_actions;
                later.push_back(later_blocks ? static_cast<double>(later_negative) / later_blocks
                                             : 0.0);
                pos.push_back(static_cast<double>(b.positive_traces));
                conv.push_back(r.converged_after ? static_cast<double>(*r.converged_after)
                                                 : INFINITY);
                unconverged += !r.converged_after;
                std::vector<Statement> learned_imp, true_imp;
                for (const auto& s : r.learned.statements)
                    if (s.kind == StatementKind::important) learned_imp.push_back(s);
                for (const auto& s : truth.statements)
                    if (s.kind == StatementKind::important) true_imp.push_back(s);
                exact_sets += learned_imp == true_imp;
            }
            const double c = median(conv);
            // The direct learner marks no attribute important, the omniscient baseline learns
            // nothing: for them there is nothing to compare.
            const std::string attributes =
                a == learn::Method::direct || a == learn::Method::omniscient
                    ? ""
                    : "; the true important attributes, exactly, in " + std::to_string(exact_sets) +
                          " of " + std::to_string(o.seeds);
            std::printf(
                "%-22s %17s%% %18s  %-18s %-8s (%zu of %zu converged%s)\n", learn::method_name(a),
                fixed1(median(neg)).c_str(), fixed1(median(pos)).c_str(),
                std::isinf(c) ? "not yet" : std::to_string(static_cast<std::size_t>(c)).c_str(),
                fixed1(median(later)).c_str(), o.seeds - unconverged, o.seeds, attributes.c_str());
        }
        progress.done();
        std::fprintf(
            stderr, "simulate: %zu runs in %.2f s\n", algorithms.size() * o.seeds,
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
        if (!keep && !per_user && o.inferred_csv.empty()) return success;
        std::vector<Curve> curves;
        std::string csv = std::string("algorithm,seed,") + csv_columns;
        // Without --csv or a plot the blocks were not kept (--per-user-csv or --inferred-csv
        // alone), and nothing needs them.
        for (std::size_t i = 0; keep && i < algorithms.size(); ++i) {
            curves.push_back(median_curve(algorithms[i], runs[i]));
            if (!o.csv.empty())
                for (std::size_t k = 0; k < o.seeds; ++k)
                    csv += csv_rows(algorithms[i], std::to_string(o.sim.seed + k), runs[i][k]);
        }
        return write_outputs(o, curves, plot_title(o, schema), true, csv, per_user, inferred);
    }

    TraceStore store(o.kb, *domain);
    // Each trace goes to the knowledge base (--kb) and to --per-user-csv's rows.
    std::function<void(const Trace&)> on_trace = store.recorder();
    if (!o.per_user_csv.empty()) {
        per_user.emplace(*domain, *users, false);
        on_trace = [&, record = on_trace](const Trace& t) {
            if (record) record(t);
            per_user->add(t);
        };
    }
    std::vector<engine::SimulationResult> results;
    std::size_t offset = 0;
    for (const learn::Method a : algorithms) {
        std::size_t done = 0;
        if (per_user) per_user->start(a, "");
        results.push_back(engine::simulate(
            schema, *users, a, o.sim, on_trace,
            [&](std::size_t t) {
                progress.tick(t - done);
                done = t;
            },
            remote.get()));
        offset += o.sim.traces;
    }
    progress.done();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    store.commit();
    print_table(results);
    // What the learner that had to find them learned: the generalised one, if it ran.
    const auto reported =
        std::find_if(results.begin(), results.end(), [](const engine::SimulationResult& r) {
            return r.method == learn::Method::generalised;
        });
    const auto& shown = reported != results.end() ? *reported : results.front();
    if (remote)
        std::printf("\n%s: learned by the server at %s, into its rule file\n",
                    learn::method_name(shown.method), o.via.c_str());
    else
        std::printf("\n%s: %s", learn::method_name(shown.method),
                    important_report(shown.method, shown.learned,
                                     learn::true_important_attributes(*users, schema), schema)
                        .c_str());
    std::fprintf(stderr, "simulate: %zu algorithm%s x %zu traces in %.2f s%s\n", algorithms.size(),
                 algorithms.size() == 1 ? "" : "s", o.sim.traces, seconds,
                 remote ? (" via " + o.via).c_str() : "");
    std::vector<Curve> curves;
    for (const auto& r : results)
        curves.push_back(curve_of(r));
    // A learner's file says which one made it, so that `rapport learn` can go on.
    const auto write_rules = [&] {
        if (o.rules_out.empty()) return;
        grammar::ensure_folder(o.rules_out);
        for (const auto& r : results) {
            RuleBase learned = r.learned;
            if (const auto a = learn::algorithm_of(r.method)) {
                learned.learned_by.learner = learn::algorithm_name(*a);
                learned.learned_by.exceptions = o.sim.exceptions;
            }
            grammar::write_file_atomically(
                (fs::path(o.rules_out) / (std::string(learn::method_name(r.method)) + ".rules"))
                    .string(),
                grammar::print_rules(learned, *domain));
        }
    };
    std::string inferred = std::string("algorithm,") + inferred_columns;
    for (const auto& r : results)
        inferred += inferred_rows(r.method, "", r.inferred, schema);
    return write_outputs(o, curves, plot_title(o, schema), false,
                         o.csv.empty() ? "" : csv_of(results), per_user, inferred, write_rules);
}

} // namespace

void add_simulate(CLI::App& app, int& exit_code) {
    auto* cmd = app.add_subcommand("simulate", "Run the paper's experiment with simulated users");
    auto o = std::make_shared<Options>();
    cmd->add_option("--domain", o->domain, "The domain file")->required();
    cmd->add_option("--users", o->users, "The simulated users: a rule file of like statements")
        ->required();
    cmd->add_option("--algorithm", o->algorithm,
                    "direct, generalised, oracle, robust, omniscient, oracle-exceptions, a "
                    "comma-separated list, or all (direct, generalised, oracle)")
        ->capture_default_str();
    cmd->add_option("--traces", o->sim.traces, "Traces per algorithm")
        ->capture_default_str()
        ->check(whole_number(1, max_traces));
    cmd->add_option("--block", o->sim.block, "Traces per block of figures (at most --traces)")
        ->capture_default_str()
        ->check(whole_number(1, max_traces));
    cmd->add_option("--seed", o->sim.seed,
                    "Seed of the users, contexts, ties, exploration and noise")
        ->capture_default_str()
        ->check(whole_number(0, std::numeric_limits<std::uint64_t>::max()));
    cmd->add_option("--replan-every", o->sim.replan_every,
                    "Recompile and re-solve every K traces (the paper: 100)")
        ->capture_default_str()
        ->check(whole_number(1, max_traces));
    cmd->add_option("--noise", o->sim.noise, "Chance that a simulated answer is flipped")
        ->capture_default_str()
        ->check(real_number(0, 1));
    cmd->add_option("--population", o->sim.population,
                    "Draw N users u1..uN once, with random profiles from the seed; each trace is "
                    "one of them (default: each trace a new user)")
        ->check(whole_number(1, max_population));
    cmd->add_option("--hide-profile", o->sim.hide_profile,
                    "Hide each profile value from the robot with chance P (once per user of "
                    "--population, else per trace); the robot infers them from the answers")
        ->check(real_number(0, 1));
    cmd->add_flag("--learn-true-profile", o->sim.learn_true_profile,
                  "With --hide-profile: the learners learn each answer at once with the user's "
                  "true values (the robot still decides without them): a bound, not a robot");
    cmd->add_option(
        "--inferred-csv", o->inferred_csv,
        "Write, after each trace of a user with hidden values, the robot's likeliest "
        "value of each beside the true one, as CSV (with --population, --hide-profile)");
    cmd->add_flag("--exceptions", o->sim.exceptions,
                  "direct, generalised and robust also learn each user's exceptions to the "
                  "group's rules (`for user` rewards)");
    cmd->add_option("--csv", o->csv, "Write the figures per block and algorithm as CSV");
    cmd->add_option("--per-user-csv", o->per_user_csv,
                    "Write one row per algorithm, user and trace as CSV (with --population)");
    cmd->add_option("--plot", o->plot,
                    "Draw the two curves of the paper's Fig. 4 (FILE.svg or FILE.png)")
        ->check(CLI::Validator(
            [](const std::string& path) -> std::string {
                if (path.ends_with(".svg") || path.ends_with(".png")) return {};
                return "the file must end in .svg or .png, found '" + path + "'";
            },
            "FILE.svg|FILE.png"));
    cmd->add_option("--plot-script", o->plot_script,
                    "Write the gnuplot script of the plot (`gnuplot FILE > plot.svg` draws it)");
    cmd->add_option("--kb", o->kb,
                    "Record the simulated traces in a knowledge base (one algorithm)");
    cmd->add_option("--rules-out", o->rules_out,
                    "Write each algorithm's final learned rule file into DIR");
    cmd->add_flag(
        "--learn-dynamics", o->sim.learn_dynamics,
        "The robot plans with dynamics it learns from its own traces instead of the declared ones");
    cmd->add_flag("--ignore-dynamics", o->sim.ignore_dynamics,
                  "The robot plans as if the context stayed as it is (the world still moves it)");
    cmd->add_option("--explore", o->explore,
                    "How the robot chooses: greedy, epsilon:E (uniformly with chance E) or "
                    "thompson (from the robust learner's posterior)")
        ->capture_default_str()
        ->check(CLI::Validator(
            [](const std::string& spec) -> std::string {
                try {
                    engine::parse_exploration(spec);
                    return {};
                } catch (const std::invalid_argument& e) {
                    return e.what();
                }
            },
            "greedy|epsilon:E|thompson"));
    cmd->add_option("--via", o->via,
                    "Drive a running `rapport serve` at http://HOST:PORT as the robot, over HTTP: "
                    "the same figures as in process, byte for byte, when the server's settings "
                    "match (GET /v1/settings; a mismatch is refused)");
    cmd->add_option("--follow", o->follow,
                    "Rule files of a fixed rule base the robot follows, learning nothing; prints "
                    "its first proposals' acceptance (what rapport evaluate estimates)")
        ->expected(1, -1);
    cmd->add_option("--seeds", o->seeds,
                    "Run N seeds from --seed on and print the medians (--plot draws them, --csv "
                    "writes every seed)")
        ->capture_default_str()
        ->check(whole_number(1, max_seeds));
    cmd->footer(
        "Per trace: a user profile and a context drawn at random; in each phase the robot proposes "
        "the valid action of best value (ties at random; --explore chooses otherwise), then after "
        "a no the best untried one; the learner consumes the trace's feedback rewards. Every "
        "algorithm sees the same users and contexts.");
    cmd->callback([o, cmd, &exit_code] {
        o->block_given = cmd->count("--block") > 0;
        o->algorithm_given = cmd->count("--algorithm") > 0;
        o->sim.explore = engine::parse_exploration(o->explore); // checked above
        o->sim.record_inferred = !o->inferred_csv.empty();
        exit_code = run_simulate(*o);
    });
}

} // namespace rapport::cli
