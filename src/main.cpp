// ifsi: stiffness of a vessel wall from its measured motion (inverse FSI on PETSc).
//   ifsi forward  -options_file options/pipe2d.opts [-E ...] [-output_dir DIR]
//   ifsi estimate -options_file options/pipe2d.opts -data DIR/interface.h5 -E0 1e5 -E_min 1e3 -E_max 1e8
//   ifsi diagnose -options_file options/pipe2d.opts -data meas.h5 [-effects a,b,...] -output_dir D
#include "ifsi/diagnose.hpp"
#include "ifsi/estimate.hpp"
#include "ifsi/forward.hpp"

#include <petscsys.h>

#include <cstring>
#include <fstream>
#include <sstream>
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

// PETSc opens every -options_file inside PetscInitialize and reports a missing one in a
// multi-line message, before our handler is in place: check them first, and the files they name
// in turn (PETSc's format: an option and its value per line, '#' starts a comment; relative paths
// are relative to the working directory). Empty when all are readable, else the one-line error.
std::string MissingOptionsFile(const std::vector<std::string> &files, const std::string &from, int depth)
{
  for (const std::string &f : files) {
    std::ifstream in(f);
    if (!in) return "cannot open options file '" + f + "'" + (from.empty() ? "" : " (named in '" + from + "'; relative paths are relative to the working directory)");
    if (depth > 16) return "options files name each other more than 16 deep (at '" + f + "')";
    std::vector<std::string> named;
    for (std::string line; std::getline(in, line);) {
      std::istringstream tok(line.substr(0, line.find('#')));
      std::string key, value;
      if (tok >> key >> value && key == "-options_file") named.push_back(value);
    }
    const std::string err = MissingOptionsFile(named, f, depth + 1);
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
      if (!std::strcmp(argv[i], "-options_file")) files.push_back(argv[i + 1]);
    const std::string err = MissingOptionsFile(files, "", 0);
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
