// `feeler <verb>`: thin front ends over the library; each verb is in its own
// file (verb.h lists them).
#include <exception>
#include <vector>

#include "verb.h"

int main(int argc, char** argv) {
  using namespace feeler::cli;
  CLI::App app{"feeler: wall mapping by touch with an active antenna"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "feeler 0.1.0");

  const std::vector<Verb> verbs = {
      AddConvertVerb(app),     AddDecodeVerb(app),   AddSimulateVerb(app),
      AddReconstructVerb(app), AddIdentifyVerb(app), AddExciteVerb(app),
      AddCampaignVerb(app),    AddDiagnoseVerb(app),
  };

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }
  try {
    for (const Verb& verb : verbs)
      if (verb.command->parsed()) return verb.run();
  } catch (const std::exception& e) {
    return Fail(std::string("internal error: ") + e.what(), kExitFailed);
  }
  return 0;
}
