// SIGKILL during `rapport ingest`, at random moments: the knowledge base stays intact, each
// trace is wholly present or absent, and running the ingest again completes the set.
#include "grammar/file_io.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/process.hpp"
#include "tests/support/random_traces.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sys/resource.h>
#include <sys/wait.h>

using namespace rapport;
namespace fs = std::filesystem;

TEST_CASE("ingest killed at random moments, 20 times") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-crash-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string domain_path = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";
    const auto domain = testing::read_domain_file(domain_path);
    // Four files of traces; each ingest is one transaction, so each file lands whole or not.
    std::mt19937_64 rng(42);
    std::map<std::string, std::size_t> obsels_of; // trace id -> obsel count
    std::vector<std::string> files;
    constexpr int per_file_traces = 1500;
    for (int f = 0; f < 4; ++f) {
        files.push_back((dir / ("part" + std::to_string(f) + ".jsonl")).string());
        std::ofstream out(files.back());
        for (int i = 0; i < per_file_traces; ++i) {
            const Trace t = testing::random_trace(
                domain, rng, "f" + std::to_string(f) + "t" + std::to_string(i));
            obsels_of[t.id] = t.obsels.size();
            out << kb::to_json_line(t) << "\n";
        }
    }
    const std::string kb_path = (dir / "kb.db").string();
    auto ingest = [&](const std::string& file) {
        return std::vector<std::string>{RAPPORT_BINARY, "ingest",    "--kb", kb_path,
                                        "--domain",     domain_path, file};
    };
    // How long one ingest takes here, to spread the kills over it.
    const auto start = std::chrono::steady_clock::now();
    REQUIRE(testing::run({RAPPORT_BINARY, "ingest", "--kb", (dir / "timing.db").string(),
                          "--domain", domain_path, files[0]}) == 0);
    const auto duration = std::chrono::duration_cast<std::chrono::microseconds>(
        std::chrono::steady_clock::now() - start);

    int killed = 0;
    for (int round = 0; round < 20; ++round) {
        const std::string& file = files[static_cast<std::size_t>(round) % files.size()];
        const auto delay = std::chrono::microseconds(
            std::uniform_int_distribution<long>(0, duration.count() * 11 / 10)(rng));
        const int code = testing::run_and_kill(ingest(file), delay);
        killed += code == 128 + SIGKILL;
        kb::KnowledgeBase kb(kb_path, kb::OpenMode::read_write);
        auto check = kb.database().prepare("PRAGMA integrity_check");
        REQUIRE(check.step());
        CHECK(check.text(0) == "ok");
        // Every trace present has all its obsels; every file is all in or all out.
        std::map<char, std::size_t> per_file;
        kb.for_each_trace([&](const Trace& t) {
            CHECK(t.obsels.size() == obsels_of.at(t.id));
            ++per_file[t.id[1]];
        });
        for (const auto& [f, n] : per_file)
            CHECK(n == per_file_traces);
    }
    CHECK(killed >= 5); // the kills really interrupted ingests
    for (const auto& f : files)
        CHECK(testing::run(ingest(f)) == 0);
    kb::KnowledgeBase kb(kb_path, kb::OpenMode::read_only);
    CHECK(kb.stats().traces == 4 * per_file_traces);
    fs::remove_all(dir);
}

TEST_CASE("learn killed at random moments: the rule file is the old one or the new one, and the KB "
          "agrees") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-learn-crash-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string domain_path = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";
    const std::string users = RAPPORT_SOURCE_DIR "/examples/video_projection/users.rules";
    const std::string kb_path = (dir / "kb.db").string();
    REQUIRE(testing::run({RAPPORT_BINARY, "simulate", "--domain", domain_path, "--users", users,
                          "--algorithm", "direct", "--traces", "600", "--noise", "0.1", "--kb",
                          kb_path}) == 0);
    // What each algorithm writes, learned on copies.
    auto slurp = [](const fs::path& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    std::map<std::string, std::string> expected;
    for (const char* algorithm : {"direct", "generalised"}) {
        const fs::path copy = dir / (std::string(algorithm) + ".db");
        fs::copy_file(kb_path, copy);
        const fs::path rules = dir / (std::string(algorithm) + ".rules");
        REQUIRE(testing::run({RAPPORT_BINARY, "learn", "--kb", copy.string(), "--domain",
                              domain_path, "--rules", rules.string(), "--algorithm", algorithm}) ==
                0);
        expected[algorithm] = slurp(rules);
    }
    REQUIRE(expected["direct"] != expected["generalised"]);
    const fs::path rules = dir / "learned.rules";
    auto learn = [&](const char* algorithm) {
        return std::vector<std::string>{RAPPORT_BINARY, "learn",     "--kb",     kb_path,
                                        "--domain",     domain_path, "--rules",  rules.string(),
                                        "--algorithm",  algorithm,   "--rebuild"};
    };
    REQUIRE(testing::run(learn("direct")) == 0);
    const auto start = std::chrono::steady_clock::now();
    REQUIRE(testing::run(learn("generalised")) == 0);
    const auto duration = std::chrono::duration_cast<std::chrono::microseconds>(
        std::chrono::steady_clock::now() - start);
    std::mt19937_64 rng(7);
    int killed = 0;
    for (int round = 0; round < 12; ++round) {
        const char* algorithm = round % 2 == 0 ? "direct" : "generalised";
        const auto delay = std::chrono::microseconds(
            std::uniform_int_distribution<long>(0, duration.count())(rng));
        killed += testing::run_and_kill(learn(algorithm), delay) == 128 + SIGKILL;
        const std::string now = slurp(rules);
        CHECK((now == expected["direct"] || now == expected["generalised"]));
        // The knowledge base names the file that is there: as its state, or as the pending one.
        kb::KnowledgeBase kb(kb_path, kb::OpenMode::read_only);
        const auto state = kb.rule_file(fs::weakly_canonical(rules).string());
        REQUIRE(state);
        const std::string hash = grammar::content_hash(now);
        CHECK((state->content_hash == hash || state->pending_hash == hash));
        auto check = kb.database().prepare("PRAGMA integrity_check");
        REQUIRE(check.step());
        CHECK(check.text(0) == "ok");
    }
    CHECK(killed >= 3);
    // A learn after the last kill completes the state; an incremental learn then changes nothing.
    REQUIRE(testing::run(learn("generalised")) == 0);
    CHECK(slurp(rules) == expected["generalised"]);
    REQUIRE(testing::run({RAPPORT_BINARY, "learn", "--kb", kb_path, "--domain", domain_path,
                          "--rules", rules.string()}) == 0);
    CHECK(slurp(rules) == expected["generalised"]);
    fs::remove_all(dir);
}

TEST_CASE("batch compile killed at random moments: a half-written table is never up to date") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-compile-crash-" + std::to_string(::getpid()));
    fs::create_directories(dir / "households");
    const std::string domain = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";
    auto write = [&](const std::string& name, const std::string& text) {
        std::ofstream(dir / "households" / name) << "rules for video_projection\n" << text;
    };
    auto slurp = [](const fs::path& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const char* outputs[] = {"rewards.npy", "states.csv",  "actions.csv",
                             "policy.csv",  "policy.json", "manifest.json"};
    // Every output of every household, as a clean compile makes it.
    auto snapshot = [&](const fs::path& out) {
        std::map<std::string, std::string> files;
        for (const auto& household : fs::directory_iterator(out))
            if (household.is_directory())
                for (const char* name : outputs)
                    files[household.path().filename().string() + "/" + name] =
                        slurp(household.path() / name);
        return files;
    };
    auto compile = [&](const fs::path& out) {
        return std::vector<std::string>{RAPPORT_BINARY, "compile",
                                        "--domain",     domain,
                                        "--each",       (dir / "households").string(),
                                        "-o",           out.string(),
                                        "-j",           "2"};
    };
    // Two versions of eight households, each compiled cleanly once.
    auto version = [&](int v) {
        for (int h = 0; h < 8; ++h)
            write("h" + std::to_string(h) + ".rules",
                  "reward propose_drama when gender = female => 0." + std::to_string(v) +
                      std::to_string(h) + "\nreward set_volume_high => -0." + std::to_string(v) +
                      "\n");
    };
    std::map<int, std::map<std::string, std::string>> expected;
    for (int v : {1, 2}) {
        version(v);
        const fs::path out = dir / ("clean" + std::to_string(v));
        REQUIRE(testing::run(compile(out)) == 0);
        expected[v] = snapshot(out);
    }
    const fs::path out = dir / "out";
    version(1);
    REQUIRE(testing::run(compile(out)) == 0);
    const auto start = std::chrono::steady_clock::now();
    version(2);
    REQUIRE(testing::run(compile(dir / "timing")) == 0);
    const auto duration = std::chrono::duration_cast<std::chrono::microseconds>(
        std::chrono::steady_clock::now() - start);
    std::mt19937_64 rng(11);
    int killed = 0;
    for (int round = 0; round < 12; ++round) {
        const int v = round % 2 == 0 ? 2 : 1;
        version(v);
        const auto delay = std::chrono::microseconds(
            std::uniform_int_distribution<long>(0, duration.count())(rng));
        killed += testing::run_and_kill(compile(out), delay) == 128 + SIGKILL;
        // A household with a manifest has the outputs of one clean compile, all of them.
        for (const auto& household : fs::directory_iterator(out)) {
            const std::string name = household.path().filename().string();
            const fs::path manifest = household.path() / "manifest.json";
            if (!fs::exists(manifest)) continue; // not up to date: the next compile redoes it
            const int made = slurp(manifest) == expected[1][name + "/manifest.json"] ? 1 : 2;
            INFO("round ", round, ", ", name);
            CHECK(slurp(manifest) == expected[made][name + "/manifest.json"]);
            for (const char* file : outputs)
                CHECK(slurp(household.path() / file) == expected[made][name + "/" + file]);
        }
    }
    CHECK(killed >= 3);
    // A compile after the last kill brings every household up to date.
    version(2);
    REQUIRE(testing::run(compile(out)) == 0);
    CHECK(snapshot(out) == expected[2]);
    fs::remove_all(dir);
}

TEST_CASE("two compiles of different versions into one folder at once never mix them") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-compile-race-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const std::string domain = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";
    auto slurp = [](const fs::path& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const char* outputs[] = {"rewards.npy", "valid.npy",   "states.csv",   "actions.csv",
                             "policy.csv",  "policy.json", "manifest.json"};
    // Two versions of eight households, in two folders: the same names, other rules.
    constexpr int households = 8;
    for (int v : {1, 2}) {
        fs::create_directories(dir / ("v" + std::to_string(v)));
        for (int h = 0; h < households; ++h)
            std::ofstream(dir / ("v" + std::to_string(v)) / ("h" + std::to_string(h) + ".rules"))
                << "rules for video_projection\nreward propose_drama when gender = female => 0."
                << v << h << "\nreward set_volume_high => -0." << v << "\n";
    }
    auto compile = [&](int v, const fs::path& out) {
        return std::vector<std::string>{RAPPORT_BINARY, "compile",
                                        "--domain",     domain,
                                        "--each",       (dir / ("v" + std::to_string(v))).string(),
                                        "-o",           out.string(),
                                        "-j",           "2"};
    };
    // What each version's clean compile writes, household by household.
    std::map<int, std::map<std::string, std::string>> expected;
    for (int v : {1, 2}) {
        const fs::path clean = dir / ("clean" + std::to_string(v));
        REQUIRE(testing::run(compile(v, clean)) == 0);
        for (int h = 0; h < households; ++h)
            for (const char* name : outputs) {
                const std::string file = "h" + std::to_string(h) + "/" + name;
                expected[v][file] = slurp(clean / file);
            }
    }
    // The manifest vouches for each output by its FNV-1a hash (grammar::content_hash).
    const std::string& manifest = expected[1]["h0/manifest.json"];
    for (const char* name : outputs) {
        if (std::string(name) == "manifest.json") continue;
        const auto at = manifest.find("\"hash\": \"", manifest.find(std::string("\"") + name));
        CHECK(at != std::string::npos);
        if (at == std::string::npos) continue;
        CHECK(manifest.substr(at + 9, 16) ==
              grammar::content_hash(expected[1][std::string("h0/") + name]));
    }
    const fs::path out = dir / "out";
    int mixed = 0;
    for (int round = 0; round < 8; ++round) {
        const int first = round % 2 == 0 ? 1 : 2;
        const pid_t a = testing::spawn(compile(first, out));
        const pid_t b = testing::spawn(compile(3 - first, out));
        CHECK(testing::wait_for(a) == 0);
        CHECK(testing::wait_for(b) == 0);
        // Every household's outputs are all of the version its manifest names.
        for (int h = 0; h < households; ++h) {
            const std::string name = "h" + std::to_string(h);
            const std::string now = slurp(out / name / "manifest.json");
            const int made = now == expected[1][name + "/manifest.json"]   ? 1
                             : now == expected[2][name + "/manifest.json"] ? 2
                                                                           : 0;
            INFO("round ", round, ", ", name);
            CHECK(made != 0);
            if (made == 0) continue;
            for (const char* file : outputs) {
                const bool same = slurp(out / name / file) == expected[made][name + "/" + file];
                CHECK(same);
                mixed += !same;
            }
        }
    }
    CHECK(mixed == 0);
    fs::remove_all(dir);
}

TEST_CASE("compile's peak memory is its tables, MDP and solution, not its text outputs") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-compile-memory-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    // 4^7 situations of long names, 4 phases of 5 actions: 65,537 states, 6.25 MiB of tables,
    // and some 40 MB of states.csv, policy.csv and policy.json.
    {
        std::ofstream d(dir / "big.domain");
        auto attribute = [&](const char* kind, int a) {
            d << "  " << kind << "_attribute_" << a << ":";
            for (int v = 0; v < 4; ++v)
                d << (v ? " | " : " ") << "value_number_" << v;
            d << "\n";
        };
        d << "profile {\n";
        for (int a = 0; a < 3; ++a)
            attribute("profile", a);
        d << "}\nfeedback { yes = +1 no = -1 }\nactivity big {\n  context {\n";
        for (int a = 3; a < 7; ++a)
            attribute("context", a);
        d << "  }\n";
        for (int p = 0; p < 4; ++p) {
            d << "  phase phase_" << p << ":";
            for (int k = 0; k < 5; ++k)
                d << (k ? " | " : " ") << "action_" << p << "_" << k;
            d << "\n";
        }
        d << "}\n";
        std::ofstream(dir / "big.rules") << "rules for big\nreward action_0_0 => +0.5\n";
    }
    const pid_t pid =
        testing::spawn({RAPPORT_BINARY, "compile", "--domain", (dir / "big.domain").string(),
                        (dir / "big.rules").string(), "-o", (dir / "out").string()});
    int status = 0;
    struct rusage usage {};
    REQUIRE(::wait4(pid, &status, 0, &usage) == pid);
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    // The memory model (engine::phase_mdp_bytes): 5 bytes a table cell, 68 a choice, 24 a
    // state, so 464 bytes a state here; plus what any run of rapport takes (about 6 MB).
    const double states = 65537, model = states * (20 * 5 + 5 * 68 + 24);
    const double peak = static_cast<double>(usage.ru_maxrss) * 1024;
    INFO("peak RSS ", peak / 1e6, " MB, model ", model / 1e6, " MB");
#if defined(__SANITIZE_ADDRESS__)
    MESSAGE("peak RSS not judged under AddressSanitizer (its shadow memory and quarantine); the "
            "default preset judges it");
#else
    CHECK(peak < model + 16e6);
#endif
    CHECK(fs::file_size(dir / "out" / "policy.json") > 10'000'000); // the text was written
    fs::remove_all(dir);
}
