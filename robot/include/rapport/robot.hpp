// Rapport's public API, for a robot's own C++ program: load a domain and rule files, hold
// interactions with users (decide, record what the robot did, what the user answered and how
// the context changed), store each interaction in a knowledge base and learn from it.
//
// The only header Rapport installs: standard C++ types only. Nothing here throws for a wrong
// input or a failed file or database; every call that can fail returns an empty optional (or
// false) and appends what went wrong to a `Diagnostics`. A Robot may be used from several
// threads at once (decisions go on while it learns); each Interaction from one thread at a time.
//
//     rapport::robot::Diagnostics problems;
//     rapport::robot::Setup setup;
//     setup.domain = "video.domain";
//     setup.rules = {"house.rules"};            // hand-written, only read
//     setup.knowledge_base = "robot.db";
//     setup.learned_rules = "learned.rules";    // the learner's own file
//     auto robot = rapport::robot::Robot::load(setup, problems);
//     auto talk = robot->start({"ann", {{"age", "adult"}, ...}, {{"noise", "high"}, ...}},
//                              problems);
//     auto d = talk->decide("genre", problems); // the best action now, and why
//     talk->accept(*d, problems);               // the robot does it
//     talk->answer("no", problems);             // the user refuses it
//     talk->end(problems);                      // stored; learned from
#pragma once

#include <cstddef>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace rapport::robot {

enum class Severity { error, warning, note };

// One problem, as data and as the text the `rapport` command would print.
struct Diagnostic {
    Severity severity = Severity::error;
    std::string file;     // empty when no file is concerned
    unsigned line = 0;    // 1-based; 0 when the message concerns the whole file or none
    unsigned column = 0;  // 1-based, in bytes; 0 when none
    std::string message;  // "unknown value 'teen' for attribute 'age'; did you mean ...?"
    std::string rendered; // the GNU form, "file:line:column: error: message\n" and, where
                          // there is one, the source line with a caret
};
using Diagnostics = std::vector<Diagnostic>;

// True when some diagnostic is an error (the others are warnings and notes).
bool has_errors(const Diagnostics& diagnostics);

// Attribute name -> value name.
using Values = std::map<std::string, std::string>;

enum class Learning {
    after_each_interaction, // end() learns from the interaction it stores
    on_demand,              // only Robot::learn() does
};

// How a greedy decision breaks a tie between actions of equal value.
enum class Ties {
    first,  // the first in the phase's declaration order (`rapport policy`'s)
    random, // uniformly at random from the decision draws, as `rapport simulate` does
};

struct Setup {
    std::string domain;             // the domain file
    std::vector<std::string> rules; // hand-written rule files, only read
    // Optional: the SQLite knowledge base where interactions are stored (created if missing).
    std::string knowledge_base;
    // Optional (needs knowledge_base): the one rule file the learner owns and rewrites (created
    // if missing). Keep hand-written rules out of it.
    std::string learned_rules;
    // "direct", "generalised" or "robust"; empty: the one the file was learned with, else
    // robust.
    std::string algorithm;
    Learning learning = Learning::after_each_interaction;
    // The activity, when neither the domain (one activity) nor a rule file says.
    std::string activity;
    // Durable (needs knowledge_base): every recorded obsel is committed to the knowledge base
    // before the call returns, so that after a crash Robot::resume() gives the interactions
    // back; an interaction gets its trace id when it starts.
    bool durable = false;
    // Durable: each commit is also synced to the disk (survives a power cut, costs an fsync,
    // milliseconds); without it a commit survives the process being killed, not a power cut.
    bool sync_every_commit = false;
    // How decisions are made: "greedy" (the best action), "epsilon:E" (with probability E a
    // uniformly drawn open action) or "thompson" (rewards drawn from the robust learner's
    // posterior); `seed` seeds the draws, the same stream as `rapport simulate --seed`.
    std::string explore = "greedy";
    unsigned long long seed = 1;
    // With a silence value in the domain: an action left unanswered this many seconds (by the
    // obsels' times) gets it. 0: never.
    double answer_window_seconds = 0;
    Ties ties = Ties::first;
};

// One action the robot may take now.
struct Option {
    std::string action;
    double reward = 0; // its immediate reward
    double value = 0;  // its value (Q) through the remaining phases
    std::string rule;  // the rule that decided its reward, as printed in a rule file, or
                       // "no rule matched: the default reward 0"
};

struct Decision {
    std::string phase;
    double probability = 1; // that the robot's policy chooses `action` (Setup::explore)
    std::string action;     // the best action; empty when every one is forbidden or
                            // refused
    // Every action as good as it, itself included; under unknown profile values, of those the
    // ones whose answer is expected to tell the values apart best (engine::greedy_ties).
    std::vector<std::string> ties;
    double reward = 0, value = 0;     // the action's
    std::string rule;                 // the rule that decided its reward (as in Option)
    std::vector<Option> alternatives; // every other allowed, unrefused action, best first
};

// What a learning step did to the learned rule file.
struct Learned {
    std::string algorithm;
    std::size_t consumed = 0;           // feedback rewards learned from this time
    bool written = false;               // the file was created or changed
    std::vector<std::string> changes;   // one line per change ("added: reward ... => -1")
    std::size_t new_contradictions = 0; // for an expert to review (`rapport review`)
};

struct Ended {
    std::string trace;                // the id the trace was stored under; empty without a
                                      // knowledge base
    std::size_t feedback_rewards = 0; // the answers that directly follow an action
    std::optional<Learned> learned;   // when the robot learns after each interaction
};

// One observed element in the shape of the JSON Lines trace format (docs/formats.md#traces).
struct Obsel {
    std::string kind;     // "env", "robot" or "user"
    std::string at;       // ISO 8601; empty: now
    std::string subject;  // optional
    std::string action;   // robot
    std::string feedback; // user
    Values attrs;         // env: the context attributes that change
    // user: the index of the robot obsel answered; absent: the last one not yet answered.
    std::optional<std::size_t> answers;
};

// What to decide among (Interaction::decide).
struct Ask {
    std::string phase; // empty: next_phase()
    // Actions not to choose; absent: the ones the user refused in this interaction.
    std::optional<std::vector<std::string>> exclude;
};

// Who the robot interacts with, and where (the activity is the robot's: see Setup::activity).
struct Start {
    // The knowledge base's user id. Rule files' rules about this user (`for user ID`) apply to
    // this interaction's decisions, and win over the group's where they match; a user no rule
    // is about is decided for by the group's rules.
    std::string user;
    Values profile;    // the profile attributes known; one left out is unknown (decisions weigh
                       // its values, as the knowledge base inferred them: `rapport kb users`)
    Values context;    // every context attribute of the activity
    std::string trace; // the id to store the trace under; empty: the user and the start time
    std::string at;    // when it starts (ISO 8601), the time of its first obsel; empty: now
};

class Robot;

// One interaction with one user: decide, record, end. Belongs to the Robot that started it
// (must not outlive it; moving the Robot is fine). After end() every call is refused; a
// moved-from Interaction may only be destroyed or assigned to.
class Interaction {
public:
    ~Interaction();
    Interaction(Interaction&&) noexcept;
    Interaction& operator=(Interaction&&) noexcept;

    // The best action of `phase` in the current context, among the allowed actions the user
    // has not refused (answered with a negative feedback) in this interaction.
    std::optional<Decision> decide(const std::string& phase, Diagnostics& diagnostics);
    std::optional<Decision> decide(const Ask& ask, Diagnostics& diagnostics);
    // The phase to decide next: the first one, then after an action of phase P the phase after
    // P, unless the action was refused (then P again). Empty after the last phase.
    std::string next_phase() const;
    // Records one obsel as given (checked against the domain); a robot obsel of the latest
    // decision's action carries that decision's probability.
    bool record(const Obsel& obsel, Diagnostics& diagnostics);
    // The robot did the decided action (accept) or another one (act).
    bool accept(const Decision& decision, Diagnostics& diagnostics);
    bool act(const std::string& action, Diagnostics& diagnostics);
    // The user's answer, a feedback name of the domain ("yes", "no").
    bool answer(const std::string& feedback, Diagnostics& diagnostics);
    // The context changed: the attributes given take these values.
    bool observe(const Values& context, Diagnostics& diagnostics);
    // Stores the interaction as one trace in the knowledge base (when there is one) and, when
    // the robot learns after each interaction, learns from it and replans.
    // Empty when nothing was stored (the interaction stays open: end may be called again). A
    // failure to learn after storing leaves `learned` empty and says why in `diagnostics`.
    std::optional<Ended> end(Diagnostics& diagnostics);

    const std::string& user() const;
    const std::string& id() const; // the trace id; empty until end() unless durable
    std::size_t obsels() const;    // how many obsels are recorded
    // The user obsels recorded, and how many of them had a negative feedback value.
    std::pair<std::size_t, std::size_t> answers() const;
    Values context() const; // the current context

private:
    friend class Robot;
    struct State;
    explicit Interaction(std::unique_ptr<State> state);
    std::unique_ptr<State> state_;
};

// A robot: its domain, rules, knowledge base and learner. Movable, not copyable; a moved-from
// Robot may only be destroyed or assigned to.
class Robot {
public:
    // Reads and checks every file; opens (or creates) the knowledge base.
    static std::optional<Robot> load(const Setup& setup, Diagnostics& diagnostics);
    ~Robot();
    Robot(Robot&&) noexcept;
    Robot& operator=(Robot&&) noexcept;

    // Every name is checked: an unknown attribute or value, or one missing, is an error.
    std::optional<Interaction> start(const Start& start, Diagnostics& diagnostics);
    // Learns from what the knowledge base holds and the learned rule file has not consumed yet,
    // rewrites the file, reloads it and replans.
    std::optional<Learned> learn(Diagnostics& diagnostics);
    // Re-reads the hand-written and learned rule files (an expert edited them) and replans.
    bool reload(Diagnostics& diagnostics);
    // Durable robots: the interactions that were open in the knowledge base (a crash, or a
    // stop before they ended), to be continued or ended.
    std::optional<std::vector<Interaction>> resume(Diagnostics& diagnostics);
    // Open contradictions in the knowledge base, for an expert (`rapport review`).
    std::size_t open_contradictions(Diagnostics& diagnostics);

    const std::string& activity() const;
    std::vector<std::string> phases() const; // the activity's phases, in order
    // The domain's feedback names and their values, in declaration order.
    std::vector<std::pair<std::string, double>> feedback() const;
    bool learns() const;        // it has a learned rule file (Setup::learned_rules)
    const Setup& setup() const; // as loaded
    // The learning algorithm: Setup::algorithm, else the learned file's, else "robust".
    std::string algorithm() const;
    std::size_t statements() const; // in the rules decided with (hand-written and learned)
    // The traces the knowledge base holds, ended or open; nullopt (with a diagnostic) without one.
    std::optional<std::size_t> stored_traces(Diagnostics& diagnostics);

private:
    friend class Interaction;
    struct Impl;
    explicit Robot(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
};

} // namespace rapport::robot
