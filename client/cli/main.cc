#include <unistd.h>

#include <cstdio>
#include <iostream>
#include <vector>

#include "client/cli/cli.h"
#include "core/process_memory.h"

namespace adit::cli {
namespace {

std::vector<CommandRegistrar>& Registry() {
  static std::vector<CommandRegistrar> registry;
  return registry;
}

absl::Status& RunStatus() {
  static absl::Status status;
  return status;
}

}  // namespace

bool RegisterCommand(CommandRegistrar registrar) {
  Registry().push_back(std::move(registrar));
  return true;
}

CLI::App* Subcommand(CLI::App& parent, const std::string& name, const std::string& description) {
  for (CLI::App* sub : parent.get_subcommands([](CLI::App*) { return true; })) {
    if (sub->get_name() == name) return sub;
  }
  CLI::App* sub = parent.add_subcommand(name, description);
  sub->require_subcommand(0, 1);
  return sub;
}

void SetRunner(CLI::App* command, std::function<absl::Status()> body) {
  command->callback([body = std::move(body)]() { RunStatus() = body(); });
}

std::string DumpJson(const nlohmann::json& value, int indent) {
  // Strings from input files (a log line in a warning) may hold bytes that are not UTF-8:
  // written as U+FFFD instead of throwing type_error.316 after the output was produced.
  return value.dump(indent, ' ', /*ensure_ascii=*/false, nlohmann::json::error_handler_t::replace);
}

void PrintJsonResult(const nlohmann::json& result) {
  std::cout << DumpJson(result) << std::endl;
}

bool StderrIsTerminal() { return isatty(STDERR_FILENO) == 1; }

}  // namespace adit::cli

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"adit: multi-robot 2-D laser SLAM map server tools"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "adit 0.1.0");
  for (const auto& registrar : adit::cli::Registry()) registrar(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "adit: " << e.what() << " (see --help)" << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "adit: " << e.what() << std::endl;
    return 1;
  }
  const absl::Status& status = adit::cli::RunStatus();
  if (!status.ok()) {
    std::string message(status.message());
    for (char& c : message) if (c == '\n') c = ' ';
    std::cerr << "adit: error: " << message << std::endl;
    return 1;
  }
  return 0;
}
