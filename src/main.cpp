// ifsi: stiffness of a vessel wall from its measured motion (inverse FSI on PETSc).
//   ifsi forward  -options_file options/pipe2d.opts [-E ...] [-output_dir DIR]
//   ifsi estimate -options_file options/pipe2d.opts -data DIR/interface.h5 -E0 1e5 -E_min 1e3 -E_max 1e8
//   ifsi diagnose -options_file options/pipe2d.opts -data meas.h5 [-effects a,b,...] -output_dir D
#include "ifsi/diagnose.hpp"
#include "ifsi/estimate.hpp"
#include "ifsi/forward.hpp"
#include "ifsi/options.hpp"

#include <petscsys.h>
#include <strings.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace {

// User errors get one line on stderr; the error code propagates to a non-zero exit.
PetscErrorCode OneLineErrorHandler(MPI_Comm comm, int line, const char *fun, const char *file, PetscErrorCode n, PetscErrorType p, const char *mess, void *ctx)
{
  if (p == PETSC_ERROR_INITIAL) {
    PetscMPIInt rank = 0;
    MPI_Comm_rank(comm == MPI_COMM_NULL ? PETSC_COMM_WORLD : comm, &rank);
    if (!rank || comm == PETSC_COMM_SELF) {
      if (n == PETSC_ERR_USER_INPUT || n == PETSC_ERR_FILE_OPEN || n == PETSC_ERR_ARG_OUTOFRANGE || n == PETSC_ERR_SUP)
        fprintf(stderr, "ifsi: error: %s\n", mess ? mess : "");
      else
        fprintf(stderr, "ifsi: error: %s (PETSc error %d in %s at %s:%d)\n", mess ? mess : "", (int)n, fun, file, line);
      fflush(stderr);
    }
  }
  return n;
}

using Command = PetscErrorCode (*)(MPI_Comm);

// PETSc opens every -options_file inside PetscInitialize and reports a missing or malformed one
// in a multi-line message (then aborts), before our handler is in place: check them first, and
// the files they name in turn, with PETSc's rules (PetscOptionsInsertFilePetsc, 3.18: '#' starts
// a comment; per line an option and at most one value, or `alias -a -b`; "..." is one token;
// relative paths are relative to the working directory). YAML files (PetscOptionsFilename: a
// name ending in ":yaml", ".yaml", ".yml" or ".json", or a file that starts with "%YAML " or
// "---") are only checked for existence, names with ${VAR} (which PETSc expands) not at all.
// Empty when all are readable, else the one-line error.
bool ValidKey(const std::string &k) // PetscOptionsValidKey: "-x...", "--x...", not a number ("-1e3")
{
  if (k.size() < 2 || k[0] != '-') return false;
  const size_t a = k[1] == '-' ? 2 : 1;
  if (a >= k.size() || !std::isalpha((unsigned char)k[a])) return false;
  char *end; // "-inf", "-nan" are values
  (void)std::strtod(k.c_str() + a - 1, &end);
  return end == k.c_str() + a - 1 || *end == '_' || std::isalnum((unsigned char)*end);
}

std::vector<std::string> OptionTokens(const std::string &line) // split at blanks, "..." one token
{
  std::vector<std::string> t;
  for (size_t i = 0; i < line.size();) {
    if (line[i] == ' ' || line[i] == '\t' || line[i] == '\r') {
      ++i;
      continue;
    }
    if (line[i] == '"') { // (without its quotes, as PetscTokenFind gives it)
      const size_t j = std::min(line.find('"', i + 1), line.size());
      t.push_back(line.substr(i + 1, j - i - 1));
      i = j + 1;
      continue;
    }
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    t.push_back(line.substr(i, j - i));
    i = j;
  }
  return t;
}

std::string OptionsFileError(const std::vector<std::string> &files, const std::string &from, int depth)
{
  for (std::string f : files) {
    if (f.find("${") != std::string::npos) continue; // (PETSc's to expand)
    bool yaml = ifsi::EndsWith(f, ":yaml");
    if (yaml) f.resize(f.size() - 5);
    std::ifstream in(f);
    std::error_code dir;
    if (!in || std::filesystem::is_directory(f, dir)) return "cannot open options file '" + f + "'" + (from.empty() ? "" : " (named in '" + from + "'; relative paths are relative to the working directory)");
    char head[6] = {0};
    in.read(head, 6);
    in.clear(), in.seekg(0);
    yaml = yaml || ifsi::EndsWith(f, ".yaml") || ifsi::EndsWith(f, ".yml") || ifsi::EndsWith(f, ".json") || !std::strncmp(head, "%YAML ", 6) || !std::strncmp(head, "---", 3);
    if (yaml) continue;
    if (depth > 16) return "options files name each other more than 16 deep (at '" + f + "')";
    std::vector<std::string> named;
    int                      n = 0;
    for (std::string line; std::getline(in, line);) {
      std::vector<std::string> t  = OptionTokens(line.substr(0, line.find('#')));
      const std::string        at = "options file '" + f + "', line " + std::to_string(++n) + ": ";
      if (!t.empty() && t[0].empty()) t.erase(t.begin()); // (an empty first token, "", is read again)
      if (t.empty()) continue;
      const bool ali = !strcasecmp(t[0].c_str(), "alias");
      if (!ali && !ValidKey(t[0])) return at + "'" + t[0] + "' is not an option (an option starts with '-' and a letter; '#' starts a comment)";
      if (ali && (t.size() != 3 || !ValidKey(t[1]) || !ValidKey(t[2]))) return at + "an alias line is 'alias -name -other'";
      const auto key = std::find_if(t.begin() + 1, t.end(), ValidKey);
      if (!ali && key != t.end()) return at + "two options on one line ('" + t[0] + "', '" + *key + "'): one per line";
      if (!ali && t.size() > 2) return at + "'" + t[0] + "' has more than one value ('" + t[2] + "'): quote a value with blanks";
      if (!strcasecmp(t[0].c_str(), "-options_file") && t.size() == 2) named.push_back(t[1]);
    }
    const std::string err = OptionsFileError(named, f, depth + 1);
    if (!err.empty()) return err;
  }
  return "";
}

} // namespace

int main(int argc, char **argv)
{
  const char *help = "ifsi: inverse fluid-structure interaction.\nUsage: ifsi forward|estimate|diagnose -options_file FILE [options]\n";
  std::string cmd  = (argc > 1 && argv[1][0] != '-') ? argv[1] : "";
  if (!cmd.empty()) { // drop the sub-command before PETSc sees the arguments
    for (int i = 1; i < argc - 1; ++i) argv[i] = argv[i + 1];
    --argc;
  }
  // MPI first, so that a failing start ends like any failed run: every rank through MPI_Finalize
  // (which waits for all of them) after the first has printed its line. A rank that exits at
  // once can make the launcher kill the others before the line is out (PETSc then leaves MPI
  // to us: it does not finalize what it did not initialize)
  MPI_Init(&argc, &argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  {
    std::vector<std::string> files;
    for (int i = 1; i < argc - 1; ++i)
      if (!strcasecmp(argv[i], "-options_file")) files.push_back(argv[i + 1]);
    const std::string err = OptionsFileError(files, "", 0);
    if (!err.empty()) { // before PETSc: one line from the first rank
      if (!rank) fprintf(stderr, "ifsi: error: %s\n", err.c_str());
      fflush(stderr);
      MPI_Finalize();
      return 1;
    }
  }
  PetscCall(PetscInitialize(&argc, &argv, NULL, help));
  PetscBool debug = PETSC_FALSE;
  PetscCall(PetscOptionsGetBool(NULL, NULL, "-ifsi_traceback", &debug, NULL));
  if (!debug) PetscCall(PetscPushErrorHandler(OneLineErrorHandler, NULL));

  PetscFunctionList commands = NULL;
  PetscCall(PetscFunctionListAdd(&commands, "forward", ifsi::RunForward));
  PetscCall(PetscFunctionListAdd(&commands, "estimate", ifsi::RunEstimate));
  PetscCall(PetscFunctionListAdd(&commands, "diagnose", ifsi::RunDiagnose));
  Command run = NULL;
  if (cmd.empty()) cmd = "forward";
  PetscCall(PetscFunctionListFind(commands, cmd.c_str(), &run));
  PetscErrorCode ierr = 0;
  if (!run) {
    if (!rank) fprintf(stderr, "ifsi: error: unknown command '%s' (available: forward, estimate, diagnose)\n", cmd.c_str());
    ierr = 1;
  } else ierr = run(PETSC_COMM_WORLD);
  PetscCall(PetscFunctionListDestroy(&commands));
  // (a failed run leaves no half-written result: writers use temporary files + rename)
  const PetscErrorCode fin = PetscFinalize();
  MPI_Finalize();
  return ierr ? 1 : (int)fin;
}
