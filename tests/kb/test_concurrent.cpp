// Several `rapport` processes on one knowledge base or one folder at once: ingests creating the
// same new knowledge base all land, and learns writing rule files of one folder wait for each
// other instead of refusing.
#include "kb/knowledge_base.hpp"
#include "kb/schema.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/process.hpp"
#include "tests/support/random_traces.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <random>
#include <sys/file.h>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

const std::string domain_path = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";

} // namespace

TEST_CASE("ingests creating one new knowledge base at the same moment all land, 20 rounds") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-concurrent-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const auto domain = testing::read_domain_file(domain_path);
    constexpr int writers = 4;
    constexpr int per_writer = 25;
    std::vector<std::string> files;
    std::mt19937_64 rng(3);
    for (int w = 0; w < writers; ++w) {
        files.push_back((dir / ("w" + std::to_string(w) + ".jsonl")).string());
        std::ofstream out(files.back());
        for (int i = 0; i < per_writer; ++i)
            out << kb::to_json_line(testing::random_trace(
                       domain, rng, "w" + std::to_string(w) + "t" + std::to_string(i)))
                << "\n";
    }
    int failed_rounds = 0;
    for (int round = 0; round < 20; ++round) {
        const std::string kb_path = (dir / ("kb" + std::to_string(round) + ".db")).string();
        std::vector<pid_t> pids;
        for (int w = 0; w < writers; ++w)
            pids.push_back(testing::spawn({RAPPORT_BINARY, "ingest", "--kb", kb_path, "--domain",
                                           domain_path, files[static_cast<std::size_t>(w)]},
                                          (dir / ("out" + std::to_string(w))).string()));
        bool all_landed = true;
        for (int w = 0; w < writers; ++w) {
            const int code = testing::wait_for(pids[static_cast<std::size_t>(w)]);
            INFO("round ", round, ", writer ", w, ": ", slurp(dir / ("out" + std::to_string(w))));
            CHECK(code == 0);
            all_landed = all_landed && code == 0;
            // A new file is created, not upgraded: nobody says otherwise.
            CHECK(slurp(dir / ("out" + std::to_string(w))).find("upgrading") == std::string::npos);
        }
        failed_rounds += !all_landed;
        kb::KnowledgeBase kb(kb_path, kb::OpenMode::read_only);
        CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
        CHECK(kb.stats().traces == writers * per_writer);
        auto check = kb.database().prepare("PRAGMA integrity_check");
        REQUIRE(check.step());
        CHECK(check.text(0) == "ok");
    }
    CHECK(failed_rounds == 0);
    fs::remove_all(dir);
}

TEST_CASE("two learns on two rule files of one folder wait for each other and write what learns "
          "one after the other write") {
    const fs::path dir =
        fs::temp_directory_path() / ("rapport-concurrent-learn-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string users = RAPPORT_SOURCE_DIR "/examples/video_projection/users.rules";
    const std::string kb_path = (dir / "kb.db").string();
    REQUIRE(testing::run({RAPPORT_BINARY, "simulate", "--domain", domain_path, "--users", users,
                          "--algorithm", "direct", "--traces", "300", "--noise", "0.1", "--kb",
                          kb_path}) == 0);
    auto learn = [&](const fs::path& kb, const fs::path& rules, const char* algorithm) {
        return std::vector<std::string>{RAPPORT_BINARY, "learn",     "--kb",    kb.string(),
                                        "--domain",     domain_path, "--rules", rules.string(),
                                        "--algorithm",  algorithm};
    };
    // One after the other.
    const fs::path one_by_one = dir / "one-by-one";
    fs::create_directories(one_by_one);
    fs::copy_file(kb_path, dir / "one-by-one.db");
    REQUIRE(testing::run(learn(dir / "one-by-one.db", one_by_one / "a.rules", "direct")) == 0);
    REQUIRE(testing::run(learn(dir / "one-by-one.db", one_by_one / "b.rules", "generalised")) == 0);
    const std::string expected_a = slurp(one_by_one / "a.rules");
    const std::string expected_b = slurp(one_by_one / "b.rules");
    REQUIRE(!expected_a.empty());
    REQUIRE(expected_a != expected_b);

    for (int round = 0; round < 3; ++round) {
        const fs::path folder = dir / ("together" + std::to_string(round));
        fs::create_directories(folder);
        const fs::path kb = dir / ("together" + std::to_string(round) + ".db");
        // Outputs of their own: a child truncates its file only once it runs, and the previous
        // round's notices must not be read as this one's.
        const fs::path out_a = dir / ("out-a" + std::to_string(round));
        const fs::path out_b = dir / ("out-b" + std::to_string(round));
        fs::copy_file(kb_path, kb);
        // Hold the folder's lock, as a learn does, so that both start while it is taken.
        const int lock = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        REQUIRE(lock >= 0);
        REQUIRE(::flock(lock, LOCK_EX) == 0);
        const pid_t a = testing::spawn(learn(kb, folder / "a.rules", "direct"), out_a.string());
        const pid_t b =
            testing::spawn(learn(kb, folder / "b.rules", "generalised"), out_b.string());
        // Both reach the lock and say they wait (slow starters too: a sanitizer build takes
        // seconds), and neither gives up.
        const std::string notice = "learn: waiting for another learn writing in ";
        for (int tries = 0; tries < 2400; ++tries) {
            if (slurp(out_a).find(notice) != std::string::npos &&
                slurp(out_b).find(notice) != std::string::npos)
                break;
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        int status = 0;
        const bool a_ended = ::waitpid(a, &status, WNOHANG) == a;
        const bool b_ended = ::waitpid(b, &status, WNOHANG) == b;
        CHECK_FALSE(a_ended);
        CHECK_FALSE(b_ended);
        ::close(lock);
        if (!a_ended) CHECK(testing::wait_for(a) == 0);
        if (!b_ended) CHECK(testing::wait_for(b) == 0);
        INFO(slurp(out_a), slurp(out_b));
        CHECK(slurp(out_a).find("learn: waiting for another learn writing in " + folder.string() +
                                "\n") != std::string::npos);
        CHECK(slurp(folder / "a.rules") == expected_a);
        CHECK(slurp(folder / "b.rules") == expected_b);
    }
    fs::remove_all(dir);
}
