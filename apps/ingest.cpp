// `rapport ingest`: adds JSON Lines traces to a knowledge base, all of them or none.
#include "apps/cli.hpp"
#include "apps/progress.hpp"

#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "rules/error.hpp"

#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <deque>
#include <exception>
#include <functional>
#include <malloc.h>
#include <memory>
#include <mutex>
#include <poll.h>
#include <stdexcept>
#include <sys/resource.h>
#include <system_error>
#include <thread>
#include <unistd.h>
#include <utility>
#include <vector>

namespace rapport::cli {

namespace {

// Reads lines, each kept only up to `limit` bytes: the rest of a longer line is skipped in
// chunks to its newline, never held, so that memory stays bounded whatever the input (a 512 MiB
// line costs no more than a 16 MiB one). It waits for input in slices of 100 ms and gives up
// once `stop` is set, so that a pipe a live process keeps open cannot hold a reader whose
// writer has failed.
class LineReader {
public:
    enum class Status { line, too_long, end };

    LineReader(int fd, std::size_t limit, const std::atomic<bool>& stop)
        : fd_(fd)
        , limit_(limit)
        , stop_(stop)
        , buffer_(1 << 16) {}

    // The next line without its '\n' (a CR before it is the caller's), or too_long (`line`
    // then empty), or end (of the input, or on an error, or once stopped).
    Status next(std::string& line) {
        line.clear();
        if (line.capacity() < limit_) line.reserve(limit_); // once: no doubling past the limit
        bool any = false, too_long = false;
        while (true) {
            if (begin_ == end_) {
                end_ = fill();
                begin_ = 0;
                if (end_ == 0) {
                    if (!any || stopped_) return Status::end;
                    return too_long ? Status::too_long : Status::line; // a last line without '\n'
                }
            }
            any = true;
            const char* const from = buffer_.data() + begin_;
            const auto* newline = static_cast<const char*>(std::memchr(from, '\n', end_ - begin_));
            const std::size_t n =
                newline ? static_cast<std::size_t>(newline - from) : end_ - begin_;
            if (!too_long && line.size() + n > limit_) {
                too_long = true;
                line.clear();
            }
            if (!too_long) line.append(from, n);
            begin_ += n;
            if (newline) {
                ++begin_;
                return too_long ? Status::too_long : Status::line;
            }
        }
    }

    int error() const { return error_; } // errno of a failed read, else 0
    bool stopped() const { return stopped_; }

private:
    // Bytes read into the buffer; 0 at the end, on an error (error_) or once stopped.
    std::size_t fill() {
        while (!stop_.load(std::memory_order_relaxed)) {
            pollfd wait{fd_, POLLIN, 0};
            const int ready = ::poll(&wait, 1, 100);
            if (ready == 0 || (ready < 0 && errno == EINTR)) continue;
            const ssize_t got = ready < 0 ? -1 : ::read(fd_, buffer_.data(), buffer_.size());
            if (got >= 0) return static_cast<std::size_t>(got);
            if (errno == EINTR) continue;
            error_ = errno;
            return 0;
        }
        stopped_ = true;
        return 0;
    }

    int fd_;
    std::size_t limit_;
    const std::atomic<bool>& stop_;
    std::vector<char> buffer_;
    std::size_t begin_ = 0, end_ = 0;
    int error_ = 0;
    bool stopped_ = false;
};

struct IngestCounts {
    std::size_t added = 0;
    std::size_t present = 0;
    std::size_t skipped = 0;
};

// What the reading thread makes of one line, for the writing thread to land in order.
struct ReadLine {
    std::uint32_t number = 0;       // in its file, from 1
    std::vector<TraceError> errors; // too long, malformed or invalid: the line is skipped
    Trace trace;                    // otherwise valid and canonical,
    std::vector<FeedbackReward> rewards;
    std::vector<TraceError> unrewarded; // and these said if it is added
};

struct Batch {
    explicit Batch(std::size_t file = 0)
        : file(file) {}
    std::size_t file;
    std::size_t lines_read = 0; // blank ones too, for the progress line
    std::vector<ReadLine> lines;
    std::size_t bytes = 0; // of its lines, and a share for each line's and obsel's own parts
    bool file_ends = false;
    int read_errno = 0; // with file_ends: the file could not be read to its end, for this reason
};

// Lines read ahead of the writer, in bytes (and `line_bytes` more a line and `obsel_bytes` an
// obsel, for what their parsed traces hold): past this the reader waits, so that memory stays
// bounded whatever the input. One batch always goes, however large.
constexpr std::size_t read_ahead_bytes = 8 << 20;
constexpr std::size_t line_bytes = 256;
constexpr std::size_t obsel_bytes = sizeof(Obsel) + 64;

// Hands batches from the reading thread to the writing one, and the spent ones back, so that
// the reading thread frees what it allocated, off the writer's path.
class BatchQueue {
public:
    // False once the writer has stopped: the reader then gives up.
    bool push(Batch batch) {
        std::unique_lock lock(mutex_);
        while (true) {
            if (!spent_.empty()) { // freed here, unlocked, on the reading thread
                std::deque<Batch> spent;
                spent.swap(spent_);
                lock.unlock();
                spent.clear();
                lock.lock();
                continue;
            }
            if (stopping_) return false;
            if (in_flight_ == 0 || in_flight_ + batch.bytes <= read_ahead_bytes) break;
            room_.wait(lock);
        }
        in_flight_ += batch.bytes;
        waiting_.push_back(std::move(batch));
        ready_.notify_one();
        return true;
    }
    // The reading thread stopped on this (out of memory, say): the writer throws it. Copying
    // an exception_ptr allocates nothing, so this holds where a new batch could not.
    void fail(std::exception_ptr error) {
        std::lock_guard lock(mutex_);
        failure_ = std::move(error);
        ready_.notify_one();
    }
    // The next batch; the reader's failure once the batches before it are taken, as one thread
    // would have met them.
    Batch pop() {
        std::unique_lock lock(mutex_);
        ready_.wait(lock, [&] { return !waiting_.empty() || failure_; });
        if (waiting_.empty()) std::rethrow_exception(failure_);
        Batch batch = std::move(waiting_.front());
        waiting_.pop_front();
        room_.notify_one();
        return batch;
    }
    void give_back(Batch batch) {
        std::lock_guard lock(mutex_);
        in_flight_ -= batch.bytes;
        spent_.push_back(std::move(batch));
        room_.notify_one();
    }
    void stop() {
        std::lock_guard lock(mutex_);
        stopping_ = true;
        room_.notify_all();
    }
    // Read without the lock too, by a read that waits on its input, to give up.
    const std::atomic<bool>& stopping() const { return stopping_; }

private:
    std::mutex mutex_;
    std::condition_variable room_, ready_;
    std::deque<Batch> waiting_, spent_;
    std::exception_ptr failure_;
    std::size_t in_flight_ = 0; // bytes of the batches pushed and not given back
    std::atomic<bool> stopping_ = false;
};

// A batch is handed over after this many lines or bytes of them (a longer line goes alone).
constexpr std::size_t batch_lines = 256;
constexpr std::size_t batch_bytes = 1 << 20;
static_assert(batch_bytes <= read_ahead_bytes);

// The reading thread: every line of every input read, parsed, validated, canonicalized and its
// feedback rewards extracted, which is about half of an ingest's work, beside the writer.
void read_inputs(const std::vector<int>& inputs, const Domain& domain,
                 const FeedbackOptions& options, BatchQueue& queue) {
    Batch batch{0};
    try {
        std::string line; // one buffer for every line: its capacity is the limit, once
        for (std::size_t f = 0; f < inputs.size(); ++f) {
            // A CR ending the line is not counted against the limit: one byte more is kept.
            LineReader in(inputs[f], kb::max_trace_line_bytes + 1, queue.stopping());
            batch.file = f;
            std::uint32_t number = 0;
            for (LineReader::Status status; (status = in.next(line)) != LineReader::Status::end;) {
                ++number;
                ++batch.lines_read;
                ReadLine read;
                read.number = number;
                if (status == LineReader::Status::too_long) {
                    read.errors.push_back({"", kb::line_too_long_message()});
                } else {
                    if (!line.empty() && line.back() == '\r') line.pop_back();
                    if (line.find_first_not_of(" \t") == std::string::npos) continue;
                    batch.bytes += line.size();
                    auto parsed = kb::parse_trace_line(line);
                    if (auto* e = std::get_if<TraceError>(&parsed)) {
                        read.errors.push_back(std::move(*e));
                    } else {
                        read.trace = std::move(std::get<Trace>(parsed));
                        read.errors = validate_trace(read.trace, domain);
                        if (read.errors.empty()) {
                            kb::canonicalize(read.trace, domain);
                            read.rewards = extract_feedback_rewards(read.trace, domain, options);
                            read.unrewarded = unrewarded_answers(read.trace, domain, options);
                        }
                    }
                }
                batch.bytes += line_bytes + read.trace.obsels.size() * obsel_bytes;
                batch.lines.push_back(std::move(read));
                if (batch.lines.size() >= batch_lines || batch.bytes >= batch_bytes)
                    if (!queue.push(std::exchange(batch, Batch{f}))) return;
            }
            if (in.stopped()) return;
            batch.file_ends = true;
            batch.read_errno = in.error();
            if (!queue.push(std::exchange(batch, Batch{f + 1}))) return;
            if (in.error() != 0) return; // not read further: the writer stops there
        }
    } catch (...) {
        queue.fail(std::current_exception());
    }
}

int run_ingest(const std::string& kb_path, const std::string& domain_path,
               std::vector<std::string> files, bool keep_going, const FeedbackOptions& options) {
    Diagnostics diagnostics;
    const auto domain = load_domain(domain_path, diagnostics);
    if (!domain) {
        print(diagnostics);
        return input_error;
    }
    if (files.empty()) files.push_back("-");
    // Open every input before touching the knowledge base, so a typo creates nothing.
    struct Close {
        void operator()(std::FILE* f) const { std::fclose(f); }
    };
    std::vector<std::unique_ptr<std::FILE, Close>> streams; // the files opened, kept open
    std::vector<int> inputs;
    for (const auto& path : files) {
        if (path == "-") {
            inputs.push_back(STDIN_FILENO);
            continue;
        }
        streams.emplace_back(std::fopen(path.c_str(), "rb"));
        if (!streams.back()) throw IoError(path + ": cannot open: " + std::strerror(errno));
        inputs.push_back(::fileno(streams.back().get()));
    }
    kb::KnowledgeBase kb(kb_path, kb::OpenMode::create, upgrade_notice(kb_path));
    kb::Transaction transaction(kb.database());
    IngestCounts counts;
    Progress progress("ingest", "lines");
    bool failed = false; // without --keep-going, the first error stops all writing
    BatchQueue queue;
    // glibc gives the second thread a malloc arena of its own, reserving 64 MiB of address space;
    // under an address-space limit (ulimit -v) that fails and is tried again at every allocation
    // (the reader ran 40-60 times slower): there both threads share one arena. Not elsewhere,
    // where sharing it made ingest 1.14-1.42 times slower.
    if (rlimit space{}; ::getrlimit(RLIMIT_AS, &space) == 0 && space.rlim_cur != RLIM_INFINITY)
        ::mallopt(M_ARENA_MAX, 1);
    std::thread reader;
    try {
        reader = std::thread(read_inputs, std::cref(inputs), std::cref(*domain), std::cref(options),
                             std::ref(queue));
    } catch (const std::system_error& e) {
        throw std::runtime_error(std::string("cannot start the thread that reads the traces (") +
                                 e.what() +
                                 "): too little memory or too many processes for "
                                 "this user's limits (ulimit -v, ulimit -u)");
    }
    // However this thread leaves (a full disk, say), the reader stops and is joined first.
    struct Join {
        BatchQueue& queue;
        std::thread& reader;
        ~Join() {
            queue.stop();
            reader.join();
        }
    } join{queue, reader};
    for (std::size_t ended = 0; ended < files.size();) {
        Batch batch = queue.pop();
        const std::string name = files[batch.file] == "-" ? "<stdin>" : files[batch.file];
        for (ReadLine& line : batch.lines) {
            auto report = [&](const TraceError& e) {
                diagnostics.add_line(Severity::error, name, line.number,
                                     e.field.empty() ? e.message : e.field + ": " + e.message);
            };
            if (!line.errors.empty()) {
                for (const auto& e : line.errors)
                    report(e);
                failed = true;
                ++counts.skipped;
                continue;
            }
            if (failed && !keep_going) continue; // keep validating, to report every error
            switch (kb.add_trace(line.trace, line.rewards, *domain)) {
            case kb::AddOutcome::added:
                ++counts.added;
                // An answer that gives no feedback reward is kept in the trace, but said.
                for (const auto& e : line.unrewarded)
                    diagnostics.add_line(Severity::warning, name, line.number,
                                         e.field + ": " + e.message);
                break;
            case kb::AddOutcome::already_present:
                ++counts.present;
                break;
            case kb::AddOutcome::conflict:
                report({"trace", "a different trace with id '" + line.trace.id +
                                     "' is already in the knowledge base"});
                failed = true;
                ++counts.skipped;
                break;
            }
        }
        progress.tick(batch.lines_read);
        if (batch.file_ends) {
            ++ended;
            if (batch.read_errno != 0)
                throw IoError(name + ": cannot read: " + std::strerror(batch.read_errno));
        }
        queue.give_back(std::move(batch));
    }
    progress.done();
    print(diagnostics);
    if (failed && !keep_going) {
        std::fprintf(
            stderr,
            "ingest: nothing ingested: %zu line%s with errors (use --keep-going to skip them)\n",
            counts.skipped, counts.skipped == 1 ? "" : "s");
        return input_error; // the transaction rolls back
    }
    transaction.commit();
    std::printf("ingest: %zu trace%s added, %zu already present", counts.added,
                counts.added == 1 ? "" : "s", counts.present);
    if (counts.skipped > 0) std::printf(", %zu skipped", counts.skipped);
    std::printf("\n");
    return failed ? input_error : success;
}

} // namespace

void add_ingest(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("ingest", "Add interaction traces (JSON Lines) to a knowledge base");
    auto kb = std::make_shared<std::string>();
    auto domain = std::make_shared<std::string>();
    auto files = std::make_shared<std::vector<std::string>>();
    auto keep_going = std::make_shared<bool>(false);
    auto window = std::make_shared<double>(0);
    cmd->add_option("--kb", *kb, "The knowledge base (an SQLite file; created if missing)")
        ->required();
    cmd->add_option("--domain", *domain, "The domain that traces are validated against")
        ->required();
    cmd->add_flag("--keep-going", *keep_going,
                  "Skip bad lines, land the rest, list what was skipped (exit 1)");
    auto* window_option =
        cmd->add_option("--answer-window", *window,
                        "Seconds after which an unanswered robot action gets the domain's "
                        "silence value as its feedback reward")
            ->check(CLI::Validator(
                [](const std::string& input) -> std::string {
                    const char* first = input.data();
                    const char* end = input.data() + input.size();
                    double value = 0;
                    const auto [ptr, ec] = std::from_chars(first, end, value);
                    if (first == end || ptr != end || ec != std::errc() || !std::isfinite(value) ||
                        value <= 0)
                        return "expected a positive number of seconds, found '" + input + "'";
                    return {};
                },
                "a positive number"));
    cmd->add_option("files", *files,
                    "JSON Lines files, one trace per line; - (the default) reads standard input");
    cmd->footer("One invocation is one transaction: every trace lands or none does. A trace "
                "already present "
                "is skipped; a different trace under an existing id is an error.");
    cmd->callback([=, &exit_code] {
        FeedbackOptions options;
        if (window_option->count() > 0) options.answer_window_seconds = *window;
        exit_code = run_ingest(*kb, *domain, *files, *keep_going, options);
    });
}

} // namespace rapport::cli
