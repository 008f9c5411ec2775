// The `rapport` command line: one subcommand per file of apps/.
#include "apps/cli.hpp"

#include "rules/error.hpp"
#include "rules/printable.hpp"
#include "rules/suggest.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <new>
#include <string>
#include <string_view>
#include <vector>

#ifndef RAPPORT_VERSION
#define RAPPORT_VERSION "unknown"
#endif

namespace {

// An option's help text inside a sentence: its first letter in lower case, without the
// parenthesised remark that may end it ("The knowledge base (an SQLite file; ...)").
std::string lowered(std::string text) {
    if (const auto remark = text.find(" ("); remark != std::string::npos) text.erase(remark);
    if (!text.empty() && text[0] >= 'A' && text[0] <= 'Z') text[0] = char(text[0] - 'A' + 'a');
    return text;
}

// What CLI11's "rules is required" or "A subcommand is required" means, in the user's words:
// the first command on the line (from `rapport` down through the commands given) that lacks a
// required option, argument or command, named as its --help shows them. Empty when the error is
// none of these (CLI11's own words are printed then).
std::string missing(const CLI::App& command, const std::string& said) {
    std::vector<std::string> lacking;
    for (const CLI::Option* option : command.get_options()) {
        if (!option->get_required() || option->count() > 0) continue;
        // A positional by its name in capitals (RULES...), an option by its long name.
        std::string name =
            option->get_positional() ? option->get_name() : option->get_name(false, true);
        if (option->get_positional()) {
            for (auto& c : name)
                c = char(c >= 'a' && c <= 'z' ? c - 'a' + 'A' : c);
            if (option->get_items_expected_max() > 1) name += "...";
        } else if (const auto comma = name.find(','); comma != std::string::npos) {
            name = name.substr(comma + 1); // -o,--out: --out
        }
        lacking.push_back(name + " (" + lowered(option->get_description()) + ")");
    }
    if (!lacking.empty()) {
        std::string list;
        for (std::size_t i = 0; i < lacking.size(); ++i)
            list += (i == 0 ? "" : i + 1 == lacking.size() ? " and " : ", ") + lacking[i];
        return said + " needs " + list + "; " + said + " --help shows its usage";
    }
    const auto given = command.get_subcommands();
    if (command.get_require_subcommand_min() > 0 && given.empty()) {
        std::string names;
        for (const auto* sub : command.get_subcommands([](const CLI::App*) { return true; }))
            names += (names.empty() ? "" : ", ") + sub->get_name();
        return said + " needs a command: " + names + " (" + said + " --help says what each does)";
    }
    for (const auto* sub : given)
        if (auto why = missing(*sub, said + " " + sub->get_name()); !why.empty()) return why;
    return "";
}

int run(int argc, char** argv) {
    using namespace rapport;
    CLI::App app{"Rapport: robots that learn what their users like, as readable rules", "rapport"};
    app.set_version_flag("--version", "rapport " RAPPORT_VERSION);
    app.require_subcommand(1);
    int exit_code = cli::success;
    cli::add_check(app, exit_code);
    cli::add_fmt(app, exit_code);
    cli::add_ingest(app, exit_code);
    cli::add_kb(app, exit_code);
    cli::add_learn(app, exit_code);
    cli::add_compile(app, exit_code);
    cli::add_policy(app, exit_code);
    cli::add_simulate(app, exit_code);
    cli::add_review(app, exit_code);
    cli::add_gen(app, exit_code);
    cli::add_learn_dynamics(app, exit_code);
    cli::add_diff(app, exit_code);
    cli::add_serve(app, exit_code);
    cli::add_evaluate(app, exit_code);

    // CLI11 would take an unknown command for a stray argument and, with --help after it, print
    // the help of the command above and succeed: name it instead (`kb bogus` too).
    const CLI::App* command = &app;
    std::string said = "rapport";
    for (int i = 1; i < argc && argv[i][0] != '-'; ++i) {
        const auto subs = command->get_subcommands([](const CLI::App*) { return true; });
        if (subs.empty()) break;
        const auto found = std::find_if(subs.begin(), subs.end(), [&](const CLI::App* sub) {
            return sub->get_name() == argv[i];
        });
        if (found == subs.end()) {
            std::vector<std::string_view> names;
            for (const auto* sub : subs)
                names.push_back(sub->get_name());
            const std::string name = (said == "rapport" ? "" : said.substr(8) + " ") + argv[i];
            std::fprintf(stderr, "rapport: error: unknown command '%s'%s (%s --help lists them)\n",
                         printable(name).c_str(), did_you_mean(argv[i], names).c_str(),
                         said.c_str());
            return cli::usage_error;
        }
        command = *found;
        said += " " + command->get_name();
    }
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::RequiredError& e) {
        if (const auto why = missing(app, "rapport"); !why.empty()) {
            std::fprintf(stderr, "rapport: error: %s\n", why.c_str());
            // CLI11 checks what is required before what it could not place: a misspelt
            // `--domian` would go unsaid, though it is often why --domain is missing.
            std::string extras;
            for (const auto& extra : app.remaining(true))
                if (extra != "--") extras += " '" + printable(extra) + "'";
            if (!extras.empty())
                std::fprintf(stderr, "rapport: error: not understood:%s\n", extras.c_str());
            return cli::usage_error;
        }
        std::fprintf(stderr, "%s\nRun with --help for more information.\n",
                     printable(e.what()).c_str());
        return cli::usage_error;
    } catch (const CLI::ParseError& e) {
        // CLI11's own words quote the argument as given: escaped, like any text from a user.
        std::fprintf(stderr, "%s\nRun with --help for more information.\n",
                     printable(e.what()).c_str());
        return cli::usage_error;
    } catch (const cli::UsageError& e) {
        std::fprintf(stderr, "rapport: error: %s\n", printable(e.what()).c_str());
        return cli::usage_error;
    } catch (const IoError& e) {
        // Messages quote paths and names from the user or a knowledge base: escaped.
        std::fprintf(stderr, "rapport: error: %s\n", printable(e.what()).c_str());
        return cli::io_error;
    } catch (const std::filesystem::filesystem_error& e) {
        // A file operation the command did not check more precisely itself.
        const std::string path = e.path1().empty() ? "a file" : e.path1().string();
        std::fprintf(stderr, "rapport: error: %s: %s\n", printable(path).c_str(),
                     std::strerror(e.code().value()));
        return cli::io_error;
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "rapport: error: out of memory; the input is too large for this "
                             "machine's memory or the process's limit (ulimit -v)\n");
        return cli::io_error;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "rapport: error: %s\n", printable(e.what()).c_str());
        return cli::io_error;
    }
    return exit_code;
}

} // namespace

int main(int argc, char** argv) {
    int code = run(argc, argv);
    // Results go to standard output through stdio: a full disk or a closed pipe shows only
    // when the buffer is flushed, and must not pass for success.
    errno = 0;
    if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
        std::fprintf(stderr, "rapport: error: standard output: cannot write%s%s\n",
                     errno ? ": " : "", errno ? std::strerror(errno) : "");
        code = rapport::cli::io_error;
    }
    return code;
}
