// Rapport's benchmarks: every hot path against a bound measured in the same run (issue 8).
// Google Benchmark times each workload; the table at the end judges each target as a ratio, so
// it holds on a shared, noisy machine. `--quick` runs smaller workloads (CI builds and runs
// that, without judging). See docs/performance.md.
#include "bench/service_load.hpp"
#include "bench/workloads.hpp"
#include "engine/compiler.hpp"
#include "engine/dynamics.hpp"
#include "engine/mdp.hpp"
#include "engine/planner.hpp"
#include "engine/simulator.hpp"
#include "engine/solver.hpp"
#include "engine/state_space.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/sqlite.hpp"
#include "kb/trace_json.hpp"
#include "learn/baselines.hpp"
#include "rules/generate.hpp"
#include "rules/limits.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace rapport;
using Clock = std::chrono::steady_clock;

namespace {

bool quick = false;
std::string rapport_exe = RAPPORT_EXE;
std::string source_dir = RAPPORT_SOURCE_DIR;
fs::path scratch;

constexpr double inf = std::numeric_limits<double>::infinity();

// Figures measured by the benchmarks, for the table at the end.
std::map<std::string, double> figure;

// The bundled example: its domain and simulated users.
struct Example {
    Domain domain;
    RuleBase users;
    Example() {
        Diagnostics diagnostics;
        const std::string dir = source_dir + "/examples/video_projection/";
        domain = *grammar::read_domain(*grammar::load_source(dir + "video.domain", diagnostics),
                                       diagnostics);
        users = *grammar::read_rules(*grammar::load_source(dir + "users.rules", diagnostics),
                                     domain, diagnostics);
    }
};

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

// The attribute sizes of a compile workload of about `states` states (4 phases of 5 actions).
std::vector<std::size_t> cardinalities_for(std::uint64_t states) {
    if (states >= 1'000'000) return {5, 5, 5, 5, 5, 5, 4, 4}; // 250,000 situations
    if (states >= 100'000) return {5, 5, 5, 5, 5, 8};         // 25,000
    return {5, 5, 5, 5, 4};                                   // 2,500
}

struct CompileWorkload {
    Domain domain;
    Schema schema;
    RuleBase rules;
    explicit CompileWorkload(std::uint64_t states)
        : domain(bench::make_domain(cardinalities_for(states), 3, 4, 5))
        , schema(domain, 0)
        , rules(bench::make_rules(schema, 10'000, 4, 7)) {}
};

// ---- parse + lower, print -------------------------------------------------------------

void parse_and_print(benchmark::State& state) {
    const std::size_t n = quick ? 10'000 : 100'000;
    const Domain domain = bench::make_domain(std::vector<std::size_t>(12, 6), 4, 2, 10);
    const Schema schema(domain, 0);
    // In canonical order, as every rule base Rapport prints is (read back or learned).
    RuleBase rules = bench::make_rules(schema, n, 5, 11);
    rules.normalize(schema);
    std::string text;
    double print_s = 0, parse_s = 0;
    for (auto _ : state) {
        auto start = Clock::now();
        text = grammar::print_rules(rules, domain);
        print_s += seconds_since(start);
        start = Clock::now();
        Diagnostics diagnostics;
        auto read = grammar::read_rules({"<bench>", text}, domain, diagnostics);
        parse_s += seconds_since(start);
        if (!read || read->statements.size() != n) {
            state.SkipWithError("rules did not read back");
            return;
        }
        benchmark::DoNotOptimize(read);
    }
    const double mb =
        static_cast<double>(text.size()) * static_cast<double>(state.iterations()) / 1e6;
    figure["parse MB/s"] = mb / parse_s;
    figure["print MB/s"] = mb / print_s;
    state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
    state.counters["parse_MB/s"] = figure["parse MB/s"];
    state.counters["print_MB/s"] = figure["print MB/s"];
}

// ---- compile ----------------------------------------------------------------------------

void compile(benchmark::State& state) {
    const auto states = static_cast<std::uint64_t>(state.range(0));
    const CompileWorkload w(states);
    const engine::StateSpace space(w.schema);
    const auto rows = static_cast<Eigen::Index>(space.states());
    const auto actions = static_cast<Eigen::Index>(w.schema.activity().actions.size());
    constexpr auto combine = engine::Combine::most_specific;
    // Compiled into again and again (as re-planning could): after this first compile, the
    // tables' memory is touched, so the timed ones measure the compile, not page faults.
    engine::CompiledRewards again;
    engine::compile_rewards(space, w.rules, combine, again);
    // The bound: the same tables filled with a constant, in memory touched before it is timed
    // and kept between runs, so that it measures the writes and not how this machine faults
    // pages in (the first touch of 100 MB took 17x the writes on one machine, 2.5x on another).
    engine::RewardTable rewards = engine::RewardTable::Zero(rows, actions);
    engine::ValidMask valid = engine::ValidMask::Constant(rows, actions, false);
    // The least time of each over the runs: the run least disturbed on a shared machine.
    double cold_s = inf, compile_s = inf, fill_s = inf;
    for (auto _ : state) {
        // What `rapport compile` pays: fresh tables, faulted in as they are first written.
        auto start = Clock::now();
        auto fresh = engine::compile_rewards(space, w.rules, combine);
        cold_s = std::min(cold_s, seconds_since(start));
        start = Clock::now();
        engine::compile_rewards(space, w.rules, combine, again);
        compile_s = std::min(compile_s, seconds_since(start));
        if (!(fresh.rewards.array() == again.rewards.array()).all() ||
            !(fresh.valid == again.valid).all())
            state.SkipWithError("compiling into earlier tables gave other tables");
        fresh = {};
        start = Clock::now();
        rewards.setConstant(0.5f);
        valid.setConstant(true);
        fill_s = std::min(fill_s, seconds_since(start));
        benchmark::DoNotOptimize(rewards.data());
        benchmark::DoNotOptimize(valid.data());
        benchmark::ClobberMemory();
    }
    const std::string at = std::to_string(space.states());
    figure["compile s @" + at] = cold_s;
    figure["recompile s @" + at] = compile_s;
    figure["compile / fill @" + at] = compile_s / fill_s;
    figure["cold compile / fill @" + at] = cold_s / fill_s;
    state.counters["states"] = static_cast<double>(space.states());
    state.counters["x_fill"] = compile_s / fill_s;
    state.counters["cold_x_fill"] = cold_s / fill_s;
}

// Peak memory of a compile, in a process of its own (its high-water mark is its own).
long kilobytes(const char* field) {
    std::ifstream status("/proc/self/status");
    for (std::string line; std::getline(status, line);)
        if (line.rfind(field, 0) == 0) return std::atol(line.c_str() + std::strlen(field));
    return -1;
}

int compile_memory_child(std::uint64_t states) {
    const CompileWorkload w(states);
    const engine::StateSpace space(w.schema);
    const long before = kilobytes("VmRSS:");
    auto compiled = engine::compile_rewards(space, w.rules, engine::Combine::most_specific);
    benchmark::DoNotOptimize(compiled.rewards.data());
    const long peak = kilobytes("VmHWM:");
    std::printf("%.4f\n", static_cast<double>(peak - before) * 1024.0 /
                              static_cast<double>(engine::table_bytes(space)));
    return 0;
}

void compile_memory(benchmark::State& state) {
    const auto states = static_cast<std::uint64_t>(state.range(0));
    double ratio = 0;
    for (auto _ : state) {
        // Appended piece by piece: g++ 12 warns (-Wrestrict, a false positive) on "'" + path.
        std::string command = "'";
        command += fs::read_symlink("/proc/self/exe").string();
        command += "' --compile-memory-child " + std::to_string(states);
        FILE* child = ::popen(command.c_str(), "r");
        if (!child || std::fscanf(child, "%lf", &ratio) != 1) state.SkipWithError("child failed");
        if (child) ::pclose(child);
    }
    figure["compile peak / table"] = ratio;
    state.counters["peak_x_table"] = ratio;
}

// ---- solve ------------------------------------------------------------------------------

// The bound for an acyclic solve: the bare backward pass over the same CSR arrays, each state
// once after its successors, writing its best Q into V and the first choice reaching it into the
// policy (what a solve gives), nothing else (no Q per choice). In reverse index order where
// every transition leads upwards, else over a reverse topological order computed once, untimed.
class BareBackward {
public:
    explicit BareBackward(const engine::Mdp& mdp)
        : mdp_(mdp) {
        if (mdp.order != engine::StateOrder::upwards) order_ = *engine::topological_order(mdp);
    }

    void run(double discount) {
        v_.resize(mdp_.states);
        policy_.resize(mdp_.states);
        // The arrays taken out once, as a hand-written loop would.
        const std::int64_t* first = mdp_.first_choice.data();
        const auto* outer = mdp_.transitions.outerIndexPtr();
        const auto* inner = mdp_.transitions.innerIndexPtr();
        const double* p = mdp_.transitions.valuePtr();
        const double* reward = mdp_.choice_reward.data();
        double* v = v_.data();
        std::int64_t* policy = policy_.data();
        const auto back_up = [&](std::uint64_t s) {
            double best = -inf;
            std::int64_t chosen = -1;
            for (std::int64_t c = first[s]; c < first[s + 1]; ++c) {
                double future = 0;
                for (auto k = outer[c]; k < outer[c + 1]; ++k)
                    future += p[k] * v[inner[k]];
                const double q = reward[c] + discount * future;
                if (q > best) {
                    best = q;
                    chosen = c;
                }
            }
            v[s] = chosen >= 0 ? best : 0;
            policy[s] = chosen;
        };
        if (order_.empty())
            for (std::uint64_t s = mdp_.states; s-- > 0;)
                back_up(s);
        else
            for (auto it = order_.rbegin(); it != order_.rend(); ++it)
                back_up(*it);
        benchmark::DoNotOptimize(v_.data());
        benchmark::DoNotOptimize(policy_.data());
    }

    // Whether a solution has the same bits.
    bool same(const engine::Solution& s) const {
        if (s.policy != policy_) return false;
        for (std::uint64_t st = 0; st < mdp_.states; ++st)
            if (s.values[static_cast<Eigen::Index>(st)] != v_[st]) return false;
        return true;
    }

private:
    const engine::Mdp& mdp_;
    std::vector<std::uint64_t> order_;
    std::vector<double> v_;
    std::vector<std::int64_t> policy_;
};

// The example's phase MDPs: 0, the video projection world; 1, the world whose context moves
// (examples/dynamics). Each under the rules of its simulated users, built as `rapport compile`
// builds it, and solved as the commands solve it (into a kept Solution, Q on demand), against
// the bare backward pass; batches of solves, so that the clock's own cost is negligible.
void solve_acyclic(benchmark::State& state) {
    const bool moving = state.range(0) == 1;
    const std::string dir =
        source_dir + (moving ? "/examples/dynamics/" : "/examples/video_projection/");
    Diagnostics diagnostics;
    const Domain domain = *grammar::read_domain(
        *grammar::load_source(dir + (moving ? "film.domain" : "video.domain"), diagnostics),
        diagnostics);
    const RuleBase users = *grammar::read_rules(
        *grammar::load_source(dir + "users.rules", diagnostics), domain, diagnostics);
    const Schema schema(domain, users.activity);
    const RuleBase rules = learn::make_omniscient(schema, users)->rule_base();
    const engine::StateSpace space(schema);
    const auto compiled = engine::compile_rewards(space, rules, engine::Combine::most_specific);
    const engine::Dynamics dynamics(schema, rules);
    const engine::Mdp mdp = engine::build_phase_mdp(space, compiled, &dynamics);
    engine::SolverOptions lean, with_q;
    lean.keep_q = false;
    // The path before issue 25: the order found by a pass (leads_upwards, or a topological
    // sort), Q written for every choice.
    engine::Mdp unordered = mdp;
    unordered.order = engine::StateOrder::unknown;
    engine::Solution solution;
    BareBackward bare(mdp);
    const std::size_t batch = std::max<std::size_t>(1, 2'000'000 / mdp.states);
    // The least time of a batch of each: on a shared machine, the batch least disturbed.
    double solve_s = inf, q_s = inf, bare_s = inf;
    for (auto _ : state) {
        auto start = Clock::now();
        for (std::size_t k = 0; k < batch; ++k) {
            engine::solve(mdp, lean, solution);
            benchmark::DoNotOptimize(solution.values.data());
        }
        solve_s = std::min(solve_s, seconds_since(start));
        start = Clock::now();
        for (std::size_t k = 0; k < batch; ++k)
            bare.run(default_discount);
        bare_s = std::min(bare_s, seconds_since(start));
        if (!bare.same(solution)) state.SkipWithError("the solve and the bare pass differ");
        start = Clock::now();
        for (std::size_t k = 0; k < batch; ++k) {
            engine::solve(unordered, with_q, solution);
            benchmark::DoNotOptimize(solution.q.data());
        }
        q_s = std::min(q_s, seconds_since(start));
    }
    const std::string at = moving ? " @dynamics" : " @video";
    const auto solves = static_cast<double>(batch);
    figure["acyclic solve ms" + at] = solve_s / solves * 1e3;
    figure["acyclic sweeps" + at] = static_cast<double>(solution.sweeps);
    figure["acyclic / bare" + at] = solve_s / bare_s;
    figure["acyclic checked, Q / bare" + at] = q_s / bare_s;
    figure["acyclic states" + at] = static_cast<double>(mdp.states);
    state.counters["states"] = static_cast<double>(mdp.states);
    state.counters["us_per_solve"] = solve_s / solves * 1e6;
    state.counters["x_bare"] = solve_s / bare_s;
    state.counters["checked_q_x_bare"] = q_s / bare_s;
}

// Bytes a sweep over the MDP's own arrays reads in sequence: the transition rows (values,
// column indices, row offsets), the rewards, the choice offsets.
double sweep_bytes(const engine::Mdp& mdp) {
    const auto nnz = static_cast<double>(mdp.transitions.nonZeros());
    const auto choices = static_cast<double>(mdp.choices());
    return nnz * (sizeof(double) + sizeof(std::int64_t)) +
           choices * (sizeof(std::int64_t) + sizeof(double)) +
           static_cast<double>(mdp.states) * sizeof(std::int64_t);
}

// The cyclic workloads: 100,000 (10,000 with --quick) or 1,000,000 states x 20 actions x 5
// successors, built once.
const engine::Mdp& cyclic_mdp(bool large = false) {
    static const engine::Mdp small = bench::make_random_mdp(quick ? 10'000 : 100'000, 20, 5, 3);
    if (!large) return small;
    static const engine::Mdp big = bench::make_random_mdp(quick ? 100'000 : 1'000'000, 20, 5, 3);
    return big;
}

// The small cyclic workload's shape with every successor among its first 1,024 states: its
// sweeps read the same bytes in the same order, but V's reads stay within 8 KB, which the L1
// cache holds. A sweep of it over the read is what the solver's sweep costs without V's
// scattered reads.
constexpr std::uint64_t local_successors = 1024;
const engine::Mdp& cyclic_local_mdp() {
    static const engine::Mdp local =
        bench::make_random_mdp(quick ? 10'000 : 100'000, 20, 5, 3, local_successors);
    return local;
}

constexpr double cyclic_tolerance = 1e-6;

// The bound for a cyclic solve: the plain value-iteration loop over the CSR arrays (Jacobi
// sweeps from the previous sweep's values, double probabilities, one thread), stopping by the
// same rule as the solvers (a sweep's largest change times g / (1 - g) within the tolerance),
// so that both prove the same accuracy. Returns its sweeps.
std::size_t plain_value_iteration(const engine::Mdp& mdp, double discount, double tolerance,
                                  std::vector<double>& v) {
    const std::int64_t* first = mdp.first_choice.data();
    const auto* outer = mdp.transitions.outerIndexPtr();
    const auto* inner = mdp.transitions.innerIndexPtr();
    const double* p = mdp.transitions.valuePtr();
    const double* reward = mdp.choice_reward.data();
    v.assign(mdp.states, 0);
    std::vector<double> next(mdp.states, 0);
    for (std::size_t sweeps = 1;; ++sweeps) {
        double change = 0;
        for (std::uint64_t s = 0; s < mdp.states; ++s) {
            double best = first[s] == first[s + 1] ? 0 : -inf;
            for (std::int64_t c = first[s]; c < first[s + 1]; ++c) {
                double future = 0;
                for (auto k = outer[c]; k < outer[c + 1]; ++k)
                    future += p[k] * v[inner[k]];
                best = std::max(best, reward[c] + discount * future);
            }
            next[s] = best;
            change = std::max(change, std::abs(best - v[s]));
        }
        v.swap(next);
        if (change * discount <= tolerance * (1 - discount)) return sweeps;
    }
}

// Whether values are within `tolerance` of each other everywhere.
bool within(const engine::Values& a, const std::vector<double>& b, double tolerance) {
    for (std::size_t s = 0; s < b.size(); ++s)
        if (std::abs(a[static_cast<Eigen::Index>(s)] - b[s]) > tolerance) return false;
    return true;
}

void solve_cyclic_plain(benchmark::State& state) {
    const engine::Mdp& mdp = cyclic_mdp();
    std::vector<double> v;
    double total = 0;
    std::size_t sweeps = 0;
    for (auto _ : state) {
        const auto start = Clock::now();
        sweeps = plain_value_iteration(mdp, default_discount, cyclic_tolerance, v);
        total += seconds_since(start);
        benchmark::DoNotOptimize(v.data());
    }
    // Both are within the tolerance of V*, so within twice it of each other.
    engine::SolverOptions options;
    options.tolerance = cyclic_tolerance;
    if (!within(engine::solve(mdp, options).values, v, 2 * cyclic_tolerance))
        state.SkipWithError("solve() and the plain loop differ by more than the tolerance");
    figure["plain VI s"] = total / static_cast<double>(state.iterations());
    figure["plain VI sweeps"] = static_cast<double>(sweeps);
    state.counters["sweeps"] = static_cast<double>(sweeps);
    state.counters["ms_per_sweep"] = figure["plain VI s"] / static_cast<double>(sweeps) * 1e3;
}

// Sums [begin, end) with eight independent accumulators: the adds are eight chains, not one,
// so the read bounds the loop, not the latency of an add.
double sum_of(const double* begin, const double* end) {
    double a[8] = {};
    for (; end - begin >= 8; begin += 8)
        for (int j = 0; j < 8; ++j)
            a[j] += begin[j];
    for (; begin != end; ++begin)
        a[0] += *begin;
    return ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
}

// The seconds a read of `data` takes on `threads` threads (each its share), its sum in *sum.
double read_seconds(const std::vector<double>& data, std::size_t threads, double* sum) {
    const auto start = Clock::now();
    std::vector<double> sums(threads);
    std::vector<std::thread> others;
    const std::size_t share = data.size() / threads;
    for (std::size_t t = 1; t < threads; ++t)
        others.emplace_back([&, t] {
            sums[t] =
                sum_of(data.data() + t * share, t + 1 == threads ? data.data() + data.size()
                                                                 : data.data() + (t + 1) * share);
        });
    sums[0] = sum_of(data.data(), threads == 1 ? data.data() + data.size() : data.data() + share);
    for (auto& t : others)
        t.join();
    const double took = seconds_since(start);
    *sum = 0;
    for (const double x : sums)
        *sum += x;
    return took;
}

double median_of(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n == 0 ? 0 : n % 2 == 1 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

// Value iteration re-solving into a warmed Solution, each solve followed at once by a read of
// a sweep's bytes on one thread and on two: a pair's sweep time over the faster read's, as the
// median of the pairs, is the figure judged (the machine's speed moves from one second to the
// next, and the streaming_read benchmarks run a minute away). A fresh Solution's first solve
// faults in its buffers (Q of every choice among them), which is not a sweep's cost: that
// solve is not timed. After the read, the same for the local workload (cyclic_local_mdp),
// printed beside: the part of the ratio that V's scattered reads cost.
void solve_cyclic_vi(benchmark::State& state) {
    const engine::Mdp& mdp = cyclic_mdp();
    const engine::Mdp& local = cyclic_local_mdp();
    engine::SolverOptions options;
    options.tolerance = cyclic_tolerance;
    const std::vector<double> data(static_cast<std::size_t>(sweep_bytes(mdp) / sizeof(double)),
                                   1.0);
    if (sweep_bytes(local) != sweep_bytes(mdp)) {
        state.SkipWithError("the local workload reads other bytes");
        return; // the loop would not run: no ratios to take the median of
    }
    engine::Solution solution, local_solution;
    engine::value_iteration(mdp, options, solution);
    engine::value_iteration(local, options, local_solution);
    const auto per_pass = [&](const engine::Mdp& m, engine::Solution& s) {
        const auto start = Clock::now();
        engine::value_iteration(m, options, s);
        const double took = seconds_since(start);
        benchmark::DoNotOptimize(s.values.data());
        return std::pair{took, took / static_cast<double>(s.sweeps + 1)};
    };
    double total = 0;
    std::vector<double> ratios, local_ratios;
    for (auto _ : state) {
        const auto [took, pass] = per_pass(mdp, solution);
        total += took;
        double sum[2];
        const double read =
            std::min(read_seconds(data, 1, &sum[0]), read_seconds(data, 2, &sum[1]));
        if (sum[0] != static_cast<double>(data.size()) || sum[1] != sum[0])
            state.SkipWithError("the sum is wrong");
        ratios.push_back(pass / read);
        local_ratios.push_back(per_pass(local, local_solution).second / read);
    }
    if (!solution.converged || !local_solution.converged)
        state.SkipWithError("value iteration did not converge");
    const double per_solve = total / static_cast<double>(state.iterations());
    figure["VI sweep / read"] = median_of(ratios);
    figure["VI sweep / read least"] = *std::min_element(ratios.begin(), ratios.end());
    figure["VI sweep / read most"] = *std::max_element(ratios.begin(), ratios.end());
    figure["VI sweep / read, V in L1"] = median_of(local_ratios);
    state.counters["x_read"] = figure["VI sweep / read"];
    state.counters["x_read_V_in_L1"] = figure["VI sweep / read, V in L1"];
    // What its passes read, over the whole solve's time: its sweeps and the greedy policy's
    // pass at the end, which reads what a sweep reads (and writes Q besides).
    const double bytes = sweep_bytes(mdp) * static_cast<double>(solution.sweeps + 1);
    figure["VI s"] = per_solve;
    figure["VI sweeps"] = static_cast<double>(solution.sweeps);
    figure["VI sweep GB/s"] = bytes / per_solve / 1e9;
    state.counters["sweeps"] = static_cast<double>(solution.sweeps);
    state.counters["ms_per_sweep"] = per_solve / static_cast<double>(solution.sweeps + 1) * 1e3;
    state.counters["GB/s"] = figure["VI sweep GB/s"];
}

// engine::solve on the cyclic workloads, which picks its method (policy iteration).
void solve_cyclic(benchmark::State& state) {
    const bool large = state.range(0) == 1;
    const engine::Mdp& mdp = cyclic_mdp(large);
    engine::SolverOptions options;
    options.tolerance = cyclic_tolerance;
    options.keep_q = false;
    double total = 0;
    engine::Solution solution;
    for (auto _ : state) {
        const auto start = Clock::now();
        engine::solve(mdp, options, solution);
        total += seconds_since(start);
        benchmark::DoNotOptimize(solution.values.data());
    }
    if (!solution.converged) state.SkipWithError("the solve did not converge");
    const std::string at = large ? " @large" : " @small";
    figure["cyclic solve s" + at] = total / static_cast<double>(state.iterations());
    state.counters["states"] = static_cast<double>(mdp.states);
    state.counters["sweeps"] = static_cast<double>(solution.sweeps);
    state.counters["improvements"] = static_cast<double>(solution.iterations);
    // Backups of decided states, as a share of the full sweeps' and the final pass's.
    state.counters["decided"] = static_cast<double>(solution.decided) /
                                static_cast<double>(mdp.states * (solution.iterations + 1));
}

// The 10^6 workload's solve against the 10^5 one's, in pairs: each iteration solves both, the
// first of the pair alternating, each into its own Solution warmed by a solve before (as a
// caller re-solving after new rewards does, and as solve_large judges; the cold solves' ratio
// is printed beside). The machine's speed moves from one second to the next with what shares
// its L3 and memory (between runs the 10^6 solve moved from 1.9 to 5.0 s while the 10^5 one
// held, docs/performance.md): the median of nine pairs' ratios is the figure judged, where
// solve_cyclic/1's and /0's means of three, the cold first solve among them, were before.
void solve_cyclic_growth(benchmark::State& state) {
    const engine::Mdp& small = cyclic_mdp(false);
    const engine::Mdp& large = cyclic_mdp(true);
    engine::SolverOptions options;
    options.tolerance = cyclic_tolerance;
    options.keep_q = false;
    engine::Solution solution[2];
    const auto timed = [&](int which) {
        const auto start = Clock::now();
        engine::solve(which == 0 ? small : large, options, solution[which]);
        const double took = seconds_since(start);
        benchmark::DoNotOptimize(solution[which].values.data());
        return took;
    };
    const double cold[2] = {timed(0), timed(1)};
    std::vector<double> ratios, times[2];
    for (auto _ : state) {
        double took[2];
        const int first = static_cast<int>(ratios.size() % 2);
        took[first] = timed(first);
        took[1 - first] = timed(1 - first);
        times[0].push_back(took[0]);
        times[1].push_back(took[1]);
        ratios.push_back(took[1] / took[0]);
    }
    if (!solution[0].converged || !solution[1].converged)
        state.SkipWithError("a solve did not converge");
    figure["growth pairs"] = static_cast<double>(ratios.size());
    figure["growth median"] = median_of(ratios);
    figure["growth least"] = *std::min_element(ratios.begin(), ratios.end());
    figure["growth most"] = *std::max_element(ratios.begin(), ratios.end());
    figure["growth cold"] = cold[1] / cold[0];
    state.counters["ratio"] = figure["growth median"];
    state.counters["least"] = figure["growth least"];
    state.counters["most"] = figure["growth most"];
    state.counters["small_s"] = median_of(times[0]);
    state.counters["large_s"] = median_of(times[1]);
    state.counters["cold_small_s"] = cold[0];
    state.counters["cold_large_s"] = cold[1];
}

// The bound a value-iteration sweep is judged against: a read of as many bytes as a sweep
// reads, on one thread or on two (each half), from memory touched before it is timed.
void streaming_read(benchmark::State& state) {
    const auto threads = static_cast<std::size_t>(state.range(0));
    const engine::Mdp& mdp = cyclic_mdp();
    const std::vector<double> data(static_cast<std::size_t>(sweep_bytes(mdp) / sizeof(double)),
                                   1.0);
    double total = 0;
    for (auto _ : state) {
        double sum;
        total += read_seconds(data, threads, &sum);
        if (sum != static_cast<double>(data.size())) state.SkipWithError("the sum is wrong");
    }
    const double rate = static_cast<double>(data.size() * sizeof(double)) *
                        static_cast<double>(state.iterations()) / total;
    figure["stream GB/s @" + std::to_string(threads)] = rate / 1e9;
    state.counters["bytes_per_second"] = rate;
    state.counters["MB"] = static_cast<double>(data.size() * sizeof(double)) / 1e6;
}

void solve_cyclic_pi(benchmark::State& state) {
    const engine::Mdp& mdp = cyclic_mdp();
    engine::SolverOptions options;
    options.tolerance = cyclic_tolerance;
    double total = 0;
    engine::Solution solution;
    engine::policy_iteration(mdp, options, solution); // warmed, as value iteration's
    for (auto _ : state) {
        const auto start = Clock::now();
        engine::policy_iteration(mdp, options, solution);
        total += seconds_since(start);
        benchmark::DoNotOptimize(solution.values.data());
    }
    if (!solution.converged) state.SkipWithError("policy iteration did not converge");
    state.counters["improvements"] = static_cast<double>(solution.iterations);
    state.counters["sweeps"] = static_cast<double>(solution.sweeps);
    figure["PI s"] = total / static_cast<double>(state.iterations());
}

// The compile workloads' phase MDPs (acyclic, every transition upwards), re-solved into the
// same Solution as commands solve (Q on demand), against the bare backward pass that also
// keeps its buffers. The first, cold solve of each, which also faults in fresh memory, is timed
// apart.
void solve_large(benchmark::State& state) {
    const auto states = static_cast<std::uint64_t>(state.range(0));
    const CompileWorkload w(states);
    const engine::StateSpace space(w.schema);
    const engine::Mdp mdp = engine::build_phase_mdp(
        space, engine::compile_rewards(space, w.rules, engine::Combine::most_specific));
    engine::SolverOptions options;
    options.keep_q = false;
    engine::Solution solution;
    BareBackward bare(mdp);
    // The first, cold round of each apart; of the others, the least time of each, the round
    // least disturbed on a shared machine (the two alternate which runs first).
    double solve_s = inf, bare_s = inf, cold_solve_s = 0, cold_bare_s = 0;
    std::int64_t round = 0;
    for (auto _ : state) {
        const bool cold = round == 0, solve_first = round++ % 2 == 0;
        for (int k = 0; k < 2; ++k) {
            const auto start = Clock::now();
            if ((k == 0) == solve_first)
                engine::solve(mdp, options, solution);
            else
                bare.run(options.discount);
            const double s = seconds_since(start);
            double& into = (k == 0) == solve_first ? (cold ? cold_solve_s : solve_s)
                                                   : (cold ? cold_bare_s : bare_s);
            into = cold ? s : std::min(into, s);
        }
        if (!bare.same(solution)) state.SkipWithError("the solve and the bare pass differ");
    }
    const std::string at = std::to_string(mdp.states);
    figure["solve s @" + at] = solve_s;
    figure["solve / bare @" + at] = solve_s / bare_s;
    figure["cold solve / bare @" + at] = cold_solve_s / cold_bare_s;
    state.counters["states"] = static_cast<double>(mdp.states);
    state.counters["x_bare"] = solve_s / bare_s;
}

// ---- learn ------------------------------------------------------------------------------

void learn_feedback(benchmark::State& state) {
    const std::size_t n = quick ? 100'000 : 1'000'000;
    const Example example;
    const Schema schema(example.domain, example.users.activity);
    const engine::SimulatedUsers answers(schema, example.users);
    std::mt19937_64 rng(5);
    std::vector<FeedbackReward> feedback(n);
    for (std::size_t k = 0; k < n; ++k) {
        FeedbackReward& f = feedback[k];
        f.activity = schema.activity_index();
        f.situation.resize(schema.size());
        for (std::size_t i = 0; i < schema.size(); ++i)
            f.situation[i] = static_cast<std::uint8_t>(rng() % schema.cardinality(i));
        f.action = rng() % schema.activity().actions.size();
        f.value = answers.likes(f.action, f.situation) ? 1 : -1;
        f.id = static_cast<std::int64_t>(k + 1);
    }
    const std::size_t chunk = n / 10;
    for (auto _ : state) {
        auto learner = learn::make_learner(learn::Algorithm::generalised, schema, RuleBase{});
        const auto start = Clock::now();
        double first = 0, last = 0, before_last = 0;
        for (std::size_t k = 0; k < n; ++k) {
            learner->consume(feedback[k]);
            learner->take_contradictions();
            const std::size_t done = k + 1;
            if (done == chunk) first = seconds_since(start);
            if (done == n - chunk) before_last = seconds_since(start);
            if (done == 10'000 || done == 100'000 || done == 1'000'000)
                figure["learn s @" + std::to_string(done)] = seconds_since(start);
        }
        last = seconds_since(start) - before_last;
        figure["learn s"] = seconds_since(start);
        figure["learn last / first"] = last / first;
        benchmark::DoNotOptimize(learner->rule_base());
    }
    state.counters["feedback"] = static_cast<double>(n);
    state.counters["last_x_first"] = figure["learn last / first"];
}

// The robust learner as the simulator drives it, on an 8-attribute generated world (`rapport gen
// world --seed 1 --profile 4 --context 4 --decide-from both`, built in process): the feedback
// rewards of 1,000 simulated traces of its own run, fed trace by trace, with the rule base
// rewritten after each trace as the robot re-plans. Per feedback reward, the rewrites included.
void robust_learn(benchmark::State& state) {
    WorldOptions options;
    options.seed = 1;
    options.attributes = 8;
    options.profile = 4;
    options.decide_from = DecideFrom::both;
    const World world = generate_world(options);
    const Schema schema(world.domain, world.users.activity);
    engine::SimulationOptions run;
    run.traces = quick ? 200 : 1000;
    std::vector<std::vector<FeedbackReward>> traces;
    std::size_t n = 0;
    engine::simulate(schema, world.users, learn::Method::robust, run, [&](const Trace& trace) {
        traces.push_back(extract_feedback_rewards(trace, world.domain));
        n += traces.back().size();
    });
    // The least time of the runs: the one least disturbed by other work on the machine.
    double consume_s = inf, total_s = inf;
    for (auto _ : state) {
        auto learner = learn::make_learner(learn::Algorithm::robust, schema, RuleBase{});
        double consumed = 0;
        const auto start = Clock::now();
        for (const auto& feedback : traces) {
            const auto fed = Clock::now();
            for (const FeedbackReward& f : feedback)
                learner->consume(f);
            consumed += seconds_since(fed);
            benchmark::DoNotOptimize(learner->rule_base(learn::Learner::Order::any));
        }
        total_s = std::min(total_s, seconds_since(start));
        consume_s = std::min(consume_s, consumed);
    }
    figure["robust ms / feedback"] = total_s / static_cast<double>(n) * 1e3;
    figure["robust consume ms / feedback"] = consume_s / static_cast<double>(n) * 1e3;
    figure["robust feedback"] = static_cast<double>(n);
    state.counters["feedback"] = static_cast<double>(n);
    state.counters["us_per_feedback"] = figure["robust ms / feedback"] * 1e3;
    state.counters["consume_us_per_feedback"] = figure["robust consume ms / feedback"] * 1e3;
}

// ---- ingest -----------------------------------------------------------------------------

// Simulated traces of the example world as JSON Lines (the direct learner proposes many
// actions, so the traces are long).
std::string write_traces(std::size_t traces, std::size_t& obsels,
                         const std::string& name = "traces.jsonl") {
    const Example example;
    const Schema schema(example.domain, example.users.activity);
    engine::SimulationOptions options;
    options.traces = traces;
    options.replan_every = 1000;
    options.noise = 0.1;
    const fs::path path = scratch / name;
    std::ofstream out(path);
    obsels = 0;
    engine::simulate(schema, example.users, learn::Method::direct, options,
                     [&](const Trace& trace) {
                         obsels += trace.obsels.size();
                         out << kb::to_json_line(trace) << '\n';
                     });
    return path.string();
}

void ingest(benchmark::State& state) {
    const std::size_t traces = quick ? 10'000 : 100'000;
    std::size_t obsels = 0;
    const std::string jsonl = write_traces(traces, obsels);
    const std::string domain = source_dir + "/examples/video_projection/video.domain";
    double ingest_s = 0, bare_s = 0;
    for (auto _ : state) {
        const fs::path kb_path = scratch / "ingest.db";
        fs::remove(kb_path);
        fs::remove(kb_path.string() + "-wal");
        fs::remove(kb_path.string() + "-shm");
        const std::string command = "'" + rapport_exe + "' ingest --kb '" + kb_path.string() +
                                    "' --domain '" + domain + "' '" + jsonl + "' > /dev/null";
        auto start = Clock::now();
        if (std::system(command.c_str()) != 0) state.SkipWithError("rapport ingest failed");
        ingest_s += seconds_since(start);

        // The bound: the same rows through prepared inserts, in one transaction, into a fresh
        // knowledge base of the same schema.
        const fs::path bare_path = scratch / "bare.db";
        fs::remove(bare_path);
        fs::remove(bare_path.string() + "-wal");
        fs::remove(bare_path.string() + "-shm");
        std::vector<Trace> parsed;
        {
            std::ifstream in(jsonl);
            for (std::string line; std::getline(in, line);)
                parsed.push_back(std::get<Trace>(kb::parse_trace_line(line)));
        }
        start = Clock::now();
        {
            kb::KnowledgeBase kb(bare_path.string(), kb::OpenMode::create);
            kb::Database& db = kb.database();
            kb::Transaction t(db);
            // The loop knows its own users and profiles, so it inserts each once, the tightest
            // bound there is for those rows.
            auto user = db.prepare("INSERT INTO users (name) VALUES (?)");
            auto profile = db.prepare("INSERT INTO profiles (user_id) VALUES (?)");
            auto profile_attribute = db.prepare(
                "INSERT INTO profile_attributes (profile_id, attribute, value, seq) VALUES (?, ?, "
                "?, ?)");
            std::map<std::string, std::int64_t> user_ids;
            std::map<std::pair<std::int64_t, std::string>, std::int64_t> profile_ids;
            auto trace = db.prepare(
                "INSERT INTO traces (name, user_id, profile_id, activity) VALUES (?, ?, ?, ?)");
            auto obsel = db.prepare("INSERT INTO obsels (trace_id, seq, kind, action, feedback) "
                                    "VALUES (?, ?, ?, ?, ?)");
            auto obsel_attribute = db.prepare(
                "INSERT INTO obsel_attributes (trace_id, obsel_seq, attribute, value, seq) VALUES "
                "(?, ?, ?, ?, ?)");
            auto reward = db.prepare(
                "INSERT INTO feedback_rewards (trace_id, obsel_seq, activity, action, feedback, "
                "value) VALUES (?, ?, ?, ?, ?, ?)");
            for (const Trace& tr : parsed) {
                std::string profile_text;
                for (const auto& [k, v] : tr.profile)
                    profile_text += k + "=" + v + " ";
                auto [u, new_user] = user_ids.try_emplace(tr.user, 0);
                if (new_user) {
                    user.bind_all(tr.user).run();
                    u->second = db.last_insert_id();
                }
                const std::int64_t user_id = u->second;
                auto [p, new_profile] = profile_ids.try_emplace({user_id, profile_text}, 0);
                if (new_profile) {
                    profile.bind_all(user_id).run();
                    p->second = db.last_insert_id();
                    std::int64_t a = 0;
                    for (const auto& [k, v] : tr.profile)
                        profile_attribute.bind_all(p->second, k, v, a++).run();
                }
                const std::int64_t profile_id = p->second;
                trace.bind_all(tr.id, user_id, profile_id, tr.activity).run();
                const std::int64_t trace_id = db.last_insert_id();
                std::int64_t seq = 0;
                for (const auto& o : tr.obsels) {
                    const char* kind = o.kind == ObselKind::env     ? "env"
                                       : o.kind == ObselKind::robot ? "robot"
                                                                    : "user";
                    obsel.bind_all(trace_id, seq, kind, o.action, o.feedback).run();
                    std::int64_t a = 0;
                    for (const auto& [k, v] : o.attrs)
                        obsel_attribute.bind_all(trace_id, seq, k, v, a++).run();
                    if (o.kind == ObselKind::user)
                        reward.bind_all(trace_id, seq, tr.activity, o.action, o.feedback, 1.0)
                            .run();
                    ++seq;
                }
            }
            t.commit();
        }
        bare_s += seconds_since(start);
    }
    const double runs = static_cast<double>(state.iterations());
    figure["ingest obsels/s"] = static_cast<double>(obsels) * runs / ingest_s;
    figure["ingest / bare"] = bare_s / ingest_s;
    state.counters["obsels"] = static_cast<double>(obsels);
    state.counters["obsels/s"] = figure["ingest obsels/s"];
    state.counters["of_bare"] = figure["ingest / bare"];
}

// ---- policy query -----------------------------------------------------------------------

void policy_query(benchmark::State& state) {
    // 12 attributes of 10 values: 10^12 situations, 3 phases of 8 actions.
    const Domain domain = bench::make_domain(std::vector<std::size_t>(12, 10), 4, 3, 8);
    const Schema schema(domain, 0);
    const RuleBase rules = bench::make_rules(schema, 1'000, 4, 13);
    std::mt19937_64 rng(17);
    for (auto _ : state) {
        Situation s(schema.size());
        for (auto& v : s)
            v = static_cast<std::uint8_t>(rng() % 10);
        auto plan = engine::plan_situation(schema, rules, s, engine::Combine::most_specific,
                                           default_discount);
        benchmark::DoNotOptimize(plan.phases.data());
    }
}

// ---- simulate ---------------------------------------------------------------------------

// The README's main job: scripts/example's `rapport simulate` command (every algorithm, 1,500
// traces, the CSV, the plot and the rule files written), as a process, wall-clock time.
void simulate_readme(benchmark::State& state) {
    const std::string examples = source_dir + "/examples/video_projection/";
    const std::string out = (scratch / "experiment").string();
    fs::create_directories(out);
    const std::string command =
        "'" + rapport_exe + "' simulate --domain '" + examples + "video.domain' --users '" +
        examples + "users.rules' --algorithm all --traces 1500 --seed 1 --csv '" + out +
        "/fig4.csv' --plot '" + out + "/fig4.svg' --rules-out '" + out + "/rules' > /dev/null 2>&1";
    for (auto _ : state)
        if (std::system(command.c_str()) != 0) state.SkipWithError("rapport simulate failed");
}

// ---- the decision service --------------------------------------------------------------

// `rapport serve` on the example domain, with a knowledge base of simulated traces and the
// rule file the generalised learner made of them, and the trivial handler (the bound): both
// started once, for every number of clients, and stopped at the end (exit codes checked).
std::unique_ptr<bench::ServerProcess> trivial_server, rapport_server;

bool start_servers(std::string& error) {
    if (rapport_server) return true;
    try {
        const fs::path dir = scratch / "serve";
        fs::create_directories(dir);
        const std::string kb = (dir / "kb.db").string(), rules = (dir / "learned.rules").string();
        const std::string domain = source_dir + "/examples/video_projection/video.domain";
        std::size_t obsels = 0;
        const std::string jsonl = write_traces(quick ? 200 : 2000, obsels, "serve.jsonl");
        const std::string quiet = " > /dev/null 2>&1";
        const std::string ingest = "'" + rapport_exe + "' ingest --kb '" + kb + "' --domain '" +
                                   domain + "' '" + jsonl + "'" + quiet;
        const std::string learn = "'" + rapport_exe + "' learn --kb '" + kb + "' --domain '" +
                                  domain + "' --rules '" + rules + "' --algorithm generalised" +
                                  quiet;
        if (std::system(ingest.c_str()) != 0 || std::system(learn.c_str()) != 0) {
            error = "rapport ingest or learn failed";
            return false;
        }
        trivial_server = std::make_unique<bench::ServerProcess>(
            std::vector<std::string>{fs::read_symlink("/proc/self/exe").string(),
                                     "--trivial-server-child"},
            (dir / "trivial.err").string());
        rapport_server = std::make_unique<bench::ServerProcess>(
            std::vector<std::string>{rapport_exe, "serve", "--kb", kb, "--domain", domain,
                                     "--rules", rules, "--listen", "127.0.0.1:0", "--learn-every",
                                     "1", "--threads", std::to_string(bench::server_threads)},
            (dir / "serve.err").string());
        return true;
    } catch (const std::exception& e) {
        error = e.what();
        return false;
    }
}

void stop_servers() {
    if (trivial_server) figure["trivial exit"] = trivial_server->stop();
    if (rapport_server) figure["serve exit"] = rapport_server->stop();
}

// The 1-minute load average: how busy the shared machine was (2 cores here).
double load_average() {
    std::ifstream in("/proc/loadavg");
    double load = -1;
    in >> load;
    return load;
}

// One number of keep-alive clients: the trivial handler, then `rapport serve` deciding, then
// deciding while the learner consumes a trace after every 10 decisions.
void serve(benchmark::State& state) {
    const auto clients = static_cast<std::size_t>(state.range(0));
    std::string error;
    if (!start_servers(error)) {
        state.SkipWithError(error.c_str());
        return;
    }
    const double warmup_s = quick ? 0.1 : 0.5, measure_s = quick ? 0.3 : 3;
    bench::LoadFigures trivial, served, learning;
    for (auto _ : state) {
        using bench::Load;
        trivial =
            bench::run_load(trivial_server->port(), clients, Load::decide, warmup_s, measure_s);
        served =
            bench::run_load(rapport_server->port(), clients, Load::decide, warmup_s, measure_s);
        learning =
            bench::run_load(rapport_server->port(), clients, Load::learn, warmup_s, measure_s);
    }
    for (const auto* f : {&trivial, &served, &learning}) {
        if (error.empty() && !f->error.empty()) error = f->error;
        // Keep-alive: each client holds the one connection it opened.
        if (error.empty() && f->connections != clients)
            error = std::to_string(f->connections) + " connections for " + std::to_string(clients) +
                    " keep-alive clients";
    }
    // --quick's window is too short for every client to end a trace.
    if (error.empty() && !quick && learning.learning_steps < 1)
        error = "the learner did not run while decisions flowed";
    if (!error.empty()) {
        state.SkipWithError(error.c_str());
        return;
    }
    const std::string at = " @" + std::to_string(clients);
    figure["trivial /s" + at] = trivial.decisions_per_second;
    figure["trivial p50" + at] = trivial.p50_ms;
    figure["trivial p99" + at] = trivial.p99_ms;
    figure["serve /s" + at] = served.decisions_per_second;
    figure["serve p50" + at] = served.p50_ms;
    figure["serve p99" + at] = served.p99_ms;
    figure["learning /s" + at] = learning.decisions_per_second;
    figure["learning p50" + at] = learning.p50_ms;
    figure["learning p99" + at] = learning.p99_ms;
    figure["learning ended" + at] = static_cast<double>(learning.traces_ended);
    figure["learning steps" + at] = learning.learning_steps;
    figure["load average" + at] = load_average();
    state.counters["decisions/s"] = served.decisions_per_second;
    state.counters["of_trivial"] = served.decisions_per_second / trivial.decisions_per_second;
    state.counters["p99_ms"] = served.p99_ms;
    state.counters["learning_p99_ms"] = learning.p99_ms;
}

// Collects each run's time per iteration, for the table.
class Collector : public benchmark::ConsoleReporter {
public:
    void ReportRuns(const std::vector<Run>& runs) override {
        for (const auto& run : runs)
            if (run.error_occurred)
                failed.push_back(run.benchmark_name());
            else
                seconds[run.benchmark_name()] =
                    run.GetAdjustedRealTime() / benchmark::GetTimeUnitMultiplier(run.time_unit);
        ConsoleReporter::ReportRuns(runs);
    }
    std::map<std::string, double> seconds;
    std::vector<std::string> failed; // their figures are not judged
};

void judge(const Collector& collector) {
    const std::uint64_t big = quick ? 100'001 : 1'000'001;
    auto time_of = [&](const std::string& prefix) {
        for (const auto& [name, s] : collector.seconds)
            if (name.rfind(prefix, 0) == 0) return s;
        return 0.0;
    };
    figure["policy query ms"] = time_of("policy_query") * 1e3;
    figure["simulate s"] = time_of("simulate_readme");
    const std::string at = std::to_string(big);
    struct Row {
        std::string path, measured, target;
        bool met;
        std::vector<std::string> needs; // the benchmarks that measure it
    };
    // A --benchmark_filter may leave some out: their rows say so instead of judging zeros.
    auto ran = [&](const Row& r) {
        return std::all_of(r.needs.begin(), r.needs.end(), [&](const std::string& prefix) {
            return std::any_of(collector.seconds.begin(), collector.seconds.end(),
                               [&](const auto& run) { return run.first.rfind(prefix, 0) == 0; });
        });
    };
    auto fmt = [](const char* format, double x) {
        char buffer[64];
        std::snprintf(buffer, sizeof buffer, format, x);
        return std::string(buffer);
    };
    // A sweep's time over the time the faster read of its bytes takes (two threads on an idle
    // machine; one when the other core is busy and the second thread only slows the read), in
    // pairs read seconds apart (solve_cyclic_vi); the streaming_read benchmarks' rates beside.
    const double vi_x_stream = figure["VI sweep / read"];
    auto acyclic_row = [&](const std::string& path, const std::string& at, const std::string& arg) {
        const double ms = figure["acyclic solve ms" + at], x = figure["acyclic / bare" + at];
        return Row{path,
                   fmt("%.4f ms, ", ms) + fmt("%.2fx bare", x) +
                       fmt(" (checked, Q: %.2fx)", figure["acyclic checked, Q / bare" + at]),
                   "1 sweep, <= 1 ms, <= 1.2x",
                   figure["acyclic sweeps" + at] == 1 && ms <= 1 && x <= 1.2,
                   {"solve_acyclic/" + arg}};
    };
    std::vector<Row> rows = {
        {"parse + lower",
         fmt("%.1f MB/s", figure["parse MB/s"]),
         ">= 20 MB/s",
         figure["parse MB/s"] >= 20,
         {"parse_and_print"}},
        {"print",
         fmt("%.1f MB/s", figure["print MB/s"]),
         ">= 50 MB/s",
         figure["print MB/s"] >= 50,
         {"parse_and_print"}},
        {"compile",
         fmt("%.2fx fill", figure["compile / fill @" + at]) +
             fmt(" (fresh tables %.2fx)", figure["cold compile / fill @" + at]),
         "<= 3x fill",
         figure["compile / fill @" + at] <= 3,
         {"compile/"}},
        {"compile memory",
         fmt("%.2fx table", figure["compile peak / table"]),
         "<= 1.5x table",
         figure["compile peak / table"] <= 1.5,
         {"compile_memory"}},
        acyclic_row("solve, acyclic", " @video", "0"),
        acyclic_row("solve, acyclic dyn.", " @dynamics", "1"),
        {"solve, cyclic VI",
         fmt("sweep %.2fx the faster read", vi_x_stream) +
             fmt(" (pairs %.2f-", figure["VI sweep / read least"]) +
             fmt("%.2fx;", figure["VI sweep / read most"]) +
             fmt(" V in L1 %.2fx;", figure["VI sweep / read, V in L1"]) +
             fmt(" apart %.2fx:", std::max(figure["stream GB/s @1"], figure["stream GB/s @2"]) /
                                      figure["VI sweep GB/s"]) +
             fmt(" %.1f", figure["stream GB/s @1"]) +
             fmt(" / %.1f GB/s)", figure["stream GB/s @2"]),
         "<= 1.5x, median",
         vi_x_stream <= 1.5,
         {"solve_cyclic_vi", "streaming_read/2", "streaming_read/1"}},
        {"solve, cyclic",
         fmt("1/%.1f of plain VI", figure["plain VI s"] / figure["cyclic solve s @small"]) +
             fmt(" (PI %.1fx", figure["VI s"] / figure["PI s"]) + " VI's speed)",
         "<= 1/16, PI > VI",
         figure["plain VI s"] / figure["cyclic solve s @small"] >= 16 &&
             figure["PI s"] < figure["VI s"],
         {"solve_cyclic_plain", "solve_cyclic/0", "solve_cyclic_vi", "solve_cyclic_pi"}},
        {"solve, cyclic 10x",
         fmt("%.2fx the time", figure["growth median"]) +
             fmt(" (%.0f pairs", figure["growth pairs"]) + fmt(" %.2f-", figure["growth least"]) +
             fmt("%.2fx;", figure["growth most"]) + fmt(" cold %.2fx;", figure["growth cold"]) +
             fmt(" apart %.2fx)",
                 figure["cyclic solve s @large"] / figure["cyclic solve s @small"]),
         "<= 12x, median",
         figure["growth median"] <= 12,
         {"solve_cyclic/0", "solve_cyclic/1", "solve_cyclic_growth"}},
        {"solve, large",
         fmt("%.2fx bare backward", figure["solve / bare @" + at]) +
             fmt(" (cold %.2fx)", figure["cold solve / bare @" + at]),
         "<= 1.2x",
         figure["solve / bare @" + at] <= 1.2,
         {"solve_large"}},
        {"learn",
         fmt("%.2f s", figure["learn s"]) + fmt(", last/first %.2f", figure["learn last / first"]),
         "<= 10 s, <= 1.5",
         figure["learn s"] <= 10 && figure["learn last / first"] <= 1.5,
         {"learn"}},
        {"learn, robust",
         fmt("%.3f ms / feedback reward", figure["robust ms / feedback"]) +
             fmt(" (consume %.4f ms;", figure["robust consume ms / feedback"]) +
             fmt(" %.0f rewards)", figure["robust feedback"]),
         "<= 1 ms",
         figure["robust ms / feedback"] <= 1,
         {"robust_learn"}},
        {"ingest",
         fmt("%.0f obsels/s", figure["ingest obsels/s"]) +
             fmt(", %.0f%% of bare", 100 * figure["ingest / bare"]),
         ">= 200k/s, >= 50%",
         figure["ingest obsels/s"] >= 200'000 && figure["ingest / bare"] >= 0.5,
         {"ingest"}},
        {"policy query",
         fmt("%.2f ms", figure["policy query ms"]),
         "<= 10 ms",
         figure["policy query ms"] <= 10,
         {"policy_query"}},
        {"simulate",
         fmt("%.2f s", figure["simulate s"]),
         "<= 2 s",
         figure["simulate s"] <= 2,
         {"simulate_readme"}},
    };
    std::vector<Row> service_rows;
    for (const std::string c : {"1", "16", "64"}) {
        const std::string at = " @" + c;
        const double share = figure["serve /s" + at] / figure["trivial /s" + at];
        const std::vector<std::string> needs = {"serve/" + c + "/"};
        service_rows.push_back({"serve, " + c + " cl.", fmt("%.0f%% of trivial", 100 * share),
                                ">= 50%", share >= 0.5, needs});
        service_rows.push_back({"serve p99, " + c + " cl.",
                                fmt("%.2f ms", figure["serve p99" + at]) +
                                    fmt(" (trivial %.2f ms)", figure["trivial p99" + at]),
                                "<= 2 ms", figure["serve p99" + at] <= 2, needs});
        service_rows.push_back({"learning p99, " + c,
                                fmt("%.2f ms", figure["learning p99" + at]) +
                                    fmt(", %.0f learning steps", figure["learning steps" + at]),
                                "<= 5 ms", figure["learning p99" + at] <= 5, needs});
    }
    rows.insert(rows.end(), service_rows.begin(), service_rows.end());
    std::printf("\n%-18s %-36s %-20s %s\n", "path", "measured", "target", "");
    // A benchmark that stopped with an error (Google Benchmark's line says which) measured
    // nothing to judge.
    auto failed = [&](const Row& r) {
        return std::any_of(r.needs.begin(), r.needs.end(), [&](const std::string& prefix) {
            return std::any_of(collector.failed.begin(), collector.failed.end(),
                               [&](const std::string& name) { return name.rfind(prefix, 0) == 0; });
        });
    };
    for (const auto& r : rows)
        std::printf("%-18s %-36s %-20s %s\n", r.path.c_str(),
                    failed(r) ? "failed (see its line above)"
                    : ran(r)  ? r.measured.c_str()
                              : "not run",
                    r.target.c_str(),
                    failed(r) ? "FAILED"
                    : !ran(r) ? ""
                    : r.met   ? "met"
                              : "MISSED");
    std::printf("\ngrowth (seconds)\n");
    for (const char* what : {"compile s @", "recompile s @", "solve s @", "learn s @"})
        for (const auto& [name, value] : figure)
            if (name.rfind(what, 0) == 0) std::printf("  %-24s %.4f\n", name.c_str(), value);
    std::printf("\nacyclic solve / bare backward pass (Q on demand)\n");
    for (const char* what : {"acyclic / bare @", "solve / bare @"})
        for (const auto& [name, value] : figure)
            if (name.rfind(what, 0) == 0) std::printf("  %-24s %.3f\n", name.c_str(), value);
    std::printf("\nstreaming read of a VI sweep's bytes: %.2f GB/s on 1 thread, %.2f GB/s on 2; "
                "load average %.2f\n",
                figure["stream GB/s @1"], figure["stream GB/s @2"], load_average());
    std::printf("\nthe decision service (decisions/s, p50 / p99 ms, from the clients)\n");
    std::printf("  %-8s %-24s %-24s %-24s %s\n", "clients", "trivial handler", "rapport serve",
                "serve, learning", "traces ended, learning steps; load average");
    for (const std::string c : {"1", "16", "64"}) {
        const std::string at = " @" + c;
        if (!figure.count("learning steps" + at)) continue; // not run, or failed
        auto cell = [&](const std::string& what) {
            return fmt("%.0f/s", figure[what + " /s" + at]) +
                   fmt(", %.3f", figure[what + " p50" + at]) +
                   fmt(" / %.3f", figure[what + " p99" + at]);
        };
        std::printf("  %-8s %-24s %-24s %-24s %.0f, %.0f; %.1f\n", c.c_str(),
                    cell("trivial").c_str(), cell("serve").c_str(), cell("learning").c_str(),
                    figure["learning ended" + at], figure["learning steps" + at],
                    figure["load average" + at]);
    }
    for (const char* what : {"serve exit", "trivial exit"})
        if (figure.count(what) && figure[what] != 0)
            std::printf("  %s on SIGTERM: %.0f (expected 0)\n", what, figure[what]);
    if (quick) std::printf("\n(--quick: smaller workloads; the targets are for the full run)\n");
}

} // namespace

int main(int argc, char** argv) {
    if (argc == 3 && std::strcmp(argv[1], "--compile-memory-child") == 0)
        return compile_memory_child(std::strtoull(argv[2], nullptr, 10));
    if (argc == 2 && std::strcmp(argv[1], "--trivial-server-child") == 0)
        return bench::trivial_server_child();
    std::vector<char*> args;
    for (int i = 0; i < argc; ++i) {
        if (std::strcmp(argv[i], "--quick") == 0)
            quick = true;
        else
            args.push_back(argv[i]);
    }
    int count = static_cast<int>(args.size());
    benchmark::Initialize(&count, args.data());
    scratch = fs::temp_directory_path() / ("rapport-bench-" + std::to_string(::getpid()));
    fs::create_directories(scratch);

    using benchmark::RegisterBenchmark;
    const std::int64_t big = quick ? 100'000 : 1'000'000;
    RegisterBenchmark("parse_and_print", parse_and_print)
        ->Iterations(quick ? 1 : 3)
        ->Unit(benchmark::kMillisecond);
    for (std::int64_t n = 10'000; n <= big; n *= 10)
        RegisterBenchmark("compile", compile)->Arg(n)->Iterations(3)->Unit(benchmark::kMillisecond);
    RegisterBenchmark("compile_memory", compile_memory)
        ->Arg(big)
        ->Iterations(1)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_acyclic", solve_acyclic)
        ->Arg(0)
        ->Arg(1)
        ->Iterations(50)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_cyclic_plain", solve_cyclic_plain)
        ->Iterations(1)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_cyclic_vi", solve_cyclic_vi)
        ->Iterations(quick ? 3 : 7)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("streaming_read", streaming_read)
        ->Arg(1)
        ->Arg(2)
        ->Iterations(10)
        ->UseRealTime()
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_cyclic_pi", solve_cyclic_pi)
        ->Iterations(3)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_cyclic", solve_cyclic)
        ->Arg(0)
        ->Arg(1)
        ->Iterations(3)
        ->UseRealTime()
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("solve_cyclic_growth", solve_cyclic_growth)
        ->Iterations(quick ? 3 : 9)
        ->UseRealTime()
        ->Unit(benchmark::kMillisecond);
    for (std::int64_t n = 10'000; n <= big; n *= 10)
        RegisterBenchmark("solve_large", solve_large)
            ->Arg(n)
            ->Iterations(1 + std::max<std::int64_t>(10, 10'000'000 / n)) // the first is cold
            ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("learn", learn_feedback)->Iterations(1)->Unit(benchmark::kMillisecond);
    RegisterBenchmark("robust_learn", robust_learn)->Iterations(3)->Unit(benchmark::kMillisecond);
    RegisterBenchmark("ingest", ingest)->Iterations(1)->Unit(benchmark::kMillisecond);
    RegisterBenchmark("policy_query", policy_query)->Unit(benchmark::kMillisecond);
    RegisterBenchmark("simulate_readme", simulate_readme)
        ->Iterations(quick ? 1 : 3)
        ->Unit(benchmark::kMillisecond);
    RegisterBenchmark("serve", serve)
        ->Arg(1)
        ->Arg(16)
        ->Arg(64)
        ->Iterations(1)
        ->UseRealTime()
        ->Unit(benchmark::kMillisecond);

    Collector collector;
    benchmark::RunSpecifiedBenchmarks(&collector);
    benchmark::Shutdown();
    stop_servers();
    judge(collector);
    fs::remove_all(scratch);
    return 0;
}
