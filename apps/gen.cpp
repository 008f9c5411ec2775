// `rapport gen world`: a random domain and simulated-user model, to judge learners on worlds
// nobody tuned them to.
#include "apps/cli.hpp"

#include "grammar/file_io.hpp"
#include "grammar/printer.hpp"
#include "rules/generate.hpp"

#include <cstdio>
#include <limits>

namespace rapport::cli {

void add_gen(CLI::App& app, int& exit_code) {
    auto* gen = app.add_subcommand("gen", "Generate inputs for experiments");
    gen->require_subcommand(1);
    auto* world =
        gen->add_subcommand("world", "A random domain (world.domain) and user model (users.rules)");
    auto o = std::make_shared<WorldOptions>();
    auto out = std::make_shared<std::string>();
    world->add_option("--seed", o->seed, "The world's seed")
        ->capture_default_str()
        ->check(whole_number(0, std::numeric_limits<std::uint64_t>::max()));
    world->add_option("--attributes", o->attributes, "Profile and context attributes")
        ->capture_default_str()
        ->check(whole_number(1, 12));
    auto profile = std::make_shared<std::size_t>(0), context = std::make_shared<std::size_t>(0);
    auto* profile_option =
        world->add_option("--profile", *profile, "Profile attributes ((attributes + 1) / 2)")
            ->check(whole_number(0, 12));
    auto* context_option =
        world->add_option("--context", *context, "Context attributes (the others)")
            ->check(whole_number(0, 12));
    world->add_option("--min-values", o->min_values, "At least this many values per attribute")
        ->capture_default_str()
        ->check(whole_number(2, 12));
    world->add_option("--values", o->max_values, "At most this many values per attribute")
        ->capture_default_str()
        ->check(whole_number(2, 12));
    world->add_option("--phases", o->phases, "Phases of the activity")
        ->capture_default_str()
        ->check(whole_number(1, 12));
    world->add_option("--min-actions", o->min_actions, "At least this many actions per phase")
        ->capture_default_str()
        ->check(whole_number(2, 12));
    world->add_option("--actions", o->max_actions, "At most this many actions per phase")
        ->capture_default_str()
        ->check(whole_number(2, 12));
    world
        ->add_option("--min-deciders", o->min_deciders,
                     "At least this many attributes decide a phase")
        ->capture_default_str()
        ->check(whole_number(1, 3));
    world
        ->add_option("--max-deciders", o->max_deciders,
                     "At most this many attributes decide a phase")
        ->capture_default_str()
        ->check(whole_number(1, 3));
    auto decide_from = std::make_shared<std::string>("any");
    world
        ->add_option("--decide-from", *decide_from,
                     "Deciding attributes from: any, profile, context, or both (one of each)")
        ->capture_default_str()
        ->check(CLI::IsMember({"any", "profile", "context", "both"}));
    world->add_option("--unliked", o->unliked, "Actions of each phase that no situation likes")
        ->capture_default_str()
        ->check(whole_number(0, 11));
    world
        ->add_option("--favourite", o->favourite,
                     "Percent of situations that like the phase's favourite action")
        ->capture_default_str()
        ->check(whole_number(0, 100));
    world
        ->add_option("--multi-liked", o->multi_liked,
                     "Phases in which a situation may like more than one action")
        ->capture_default_str()
        ->check(whole_number(0, 12));
    auto* max_liked_option =
        world
            ->add_option("--max-liked", o->max_liked,
                         "In those phases, each situation likes 1 to this many actions")
            ->capture_default_str()
            ->check(whole_number(2, 12));
    world
        ->add_option("--exceptions", o->exceptions,
                     "Give K of the users u1..uN of --population one or two likes of their own")
        ->check(whole_number(0, 1'000'000));
    world
        ->add_option("--population", o->population,
                     "The users u1..uN --exceptions draws from (simulate --population N)")
        ->check(whole_number(1, 1'000'000));
    world->add_option("-o,--out", *out, "The folder to write world.domain and users.rules into")
        ->required();
    world->footer("Each phase's liked actions are decided by one to three attributes; unless "
                  "--multi-liked, every situation has exactly one liked action per phase. Given "
                  "only --seed, --attributes, --values, --phases and --actions, a seed gives the "
                  "world it gave before the other options existed.");
    world->callback([=, &exit_code] {
        if (profile_option->count() > 0 && context_option->count() > 0) {
            if (world->get_option("--attributes")->count() > 0 &&
                o->attributes != *profile + *context)
                throw UsageError("--attributes " + std::to_string(o->attributes) +
                                 " is not --profile " + std::to_string(*profile) +
                                 " plus --context " + std::to_string(*context));
            o->attributes = *profile + *context;
            if (o->attributes == 0 || o->attributes > 12)
                throw UsageError("--profile plus --context: 1 to 12 attributes, not " +
                                 std::to_string(o->attributes));
        } else if (context_option->count() > 0) {
            if (*context > o->attributes)
                throw UsageError("--context " + std::to_string(*context) +
                                 " is more than --attributes " + std::to_string(o->attributes));
            *profile = o->attributes - *context;
        }
        if (profile_option->count() > 0 || context_option->count() > 0) o->profile = *profile;
        if (max_liked_option->count() > 0 && o->multi_liked == 0)
            throw UsageError("--max-liked needs --multi-liked (the phases it applies to)");
        o->decide_from = *decide_from == "profile"   ? DecideFrom::profile
                         : *decide_from == "context" ? DecideFrom::context
                         : *decide_from == "both"    ? DecideFrom::both
                                                     : DecideFrom::any;
        if (const std::string why = world_options_error(*o); !why.empty()) throw UsageError(why);
        const World w = generate_world(*o);
        grammar::ensure_folder(*out);
        grammar::write_file_atomically(*out + "/world.domain", grammar::print_domain(w.domain));
        grammar::write_file_atomically(*out + "/users.rules",
                                       grammar::print_rules(w.users, w.domain));
        std::printf("gen: wrote %s/world.domain and %s/users.rules\n", out->c_str(), out->c_str());
        exit_code = success;
    });
}

} // namespace rapport::cli
