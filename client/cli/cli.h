// The `adit` command-line tool: each command lives in its own cmd_*.cc file and registers
// itself with ADIT_CLI_COMMAND. Conventions (docs/design.md "The command-line contract"):
// every command has --help, exits 0 on success, non-zero with a one-line error otherwise,
// and commands with a result print one JSON object as the last line of standard output.
#pragma once

#include <functional>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "absl/status/status.h"

namespace adit::cli {

// Registers a command on the root app (create subcommands with Subcommand()).
using CommandRegistrar = std::function<void(CLI::App& root)>;
bool RegisterCommand(CommandRegistrar registrar);

// Returns the existing subcommand `name` of `parent`, or creates it.
CLI::App* Subcommand(CLI::App& parent, const std::string& name, const std::string& description);

// Binds the command's body: its status becomes the exit code (0 or 1 with a one-line error).
void SetRunner(CLI::App* command, std::function<absl::Status()> body);

// JSON text of `value` (indent -1: one line) with bytes that are not UTF-8 replaced by U+FFFD.
std::string DumpJson(const nlohmann::json& value, int indent = -1);
// Prints `result` as one JSON line on stdout (the last line of the command's output).
void PrintJsonResult(const nlohmann::json& result);

// True when stderr is a terminal (progress bars only then).
bool StderrIsTerminal();

}  // namespace adit::cli

#define ADIT_CLI_CONCAT_INNER(a, b) a##b
#define ADIT_CLI_CONCAT(a, b) ADIT_CLI_CONCAT_INNER(a, b)
// ADIT_CLI_COMMAND([](CLI::App& root) { ... });
#define ADIT_CLI_COMMAND(fn) \
  static const bool ADIT_CLI_CONCAT(adit_cli_registered_, __LINE__) = ::adit::cli::RegisterCommand(fn)
