/*
 * fmi2_host: a minimal FMI 2.0 co-simulation host in plain C, for checking that the
 * project's FMUs run outside Python (issue 5, item 4). It knows nothing about Python:
 * it loads binaries/linux64/<IDENTIFIER>.so of an unzipped FMU with dlopen, resolves
 * the FMI 2.0 functions by their standard names, and drives the FMU like any FMI tool.
 *
 * Usage:
 *   fmi2_host [options] FMU_DIR IDENTIFIER GUID STEP N_STEPS
 *
 *   FMU_DIR     the unzipped FMU (holds modelDescription.xml, binaries/, resources/)
 *   IDENTIFIER  CoSimulation/@modelIdentifier
 *   GUID        fmiModelDescription/@guid
 *   STEP        communication step size [s]
 *   N_STEPS     number of steps; 0 only initializes and prints the row at t = 0
 *
 * Options (value references are those of modelDescription.xml):
 *   -p VR=VALUE      fmi2SetReal in initialization mode (parameter, start value, input)
 *   -P VR=VALUE      fmi2SetInteger in initialization mode
 *   -s K:VR=VALUE    fmi2SetReal at communication point K (0 <= K <= N_STEPS), after
 *                    initialization and before the outputs of row K are read
 *   -o VR[,VR...]    Real outputs to print (required)
 *   -n NAME          instance name (default "host")
 *   -l LIBPYTHON     dlopen LIBPYTHON with RTLD_GLOBAL before loading the FMU (the
 *                    in-program alternative to LD_PRELOAD)
 *
 * Output (stdout): CSV, header "time,vr<VR>,...", then one row per communication point
 * t_k = k * STEP (k = 0..N_STEPS), values with 17 significant digits (exact doubles).
 * Log messages of the FMU go to stderr as "[STATUS] instance (category): message".
 *
 * Exit status: 0 success; 1 usage error; 2 loading failed (the dlopen/dlsym error is
 * printed); 3 an FMI call returned fmi2Error or fmi2Fatal, or instantiation failed;
 * 4 fmi2DoStep returned fmi2Discard.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define MAX_ITEMS 256

typedef struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2GetRealTYPE *GetReal;
    fmi2DoStepTYPE *DoStep;
    fmi2TerminateTYPE *Terminate;
    fmi2FreeInstanceTYPE *FreeInstance;
} Fmi2Api;

typedef struct {
    long step;              /* communication point index; -1: initialization mode */
    fmi2ValueReference vr;
    double real;
    int integer;
    int is_integer;
} Assignment;

static const char *status_name(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "OK";
    case fmi2Warning: return "WARNING";
    case fmi2Discard: return "DISCARD";
    case fmi2Error: return "ERROR";
    case fmi2Fatal: return "FATAL";
    case fmi2Pending: return "PENDING";
    default: return "UNKNOWN";
    }
}

/* FMI 2.0: the message is a printf format string with its arguments. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (%s): ", status_name(status), instance ? instance : "?",
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *calloc_memory(size_t n, size_t size) { return calloc(n, size); }

static int usage(const char *program)
{
    fprintf(stderr,
            "usage: %s [-p VR=VALUE] [-P VR=VALUE] [-s K:VR=VALUE] [-n NAME] [-l LIBPYTHON] "
            "-o VR[,VR...] FMU_DIR IDENTIFIER GUID STEP N_STEPS\n", program);
    return 1;
}

static int parse_assignment(const char *text, long step, int is_integer, Assignment *out)
{
    char *end;
    unsigned long vr = strtoul(text, &end, 10);
    if (end == text || *end != '=')
        return 0;
    out->step = step;
    out->vr = (fmi2ValueReference)vr;
    out->is_integer = is_integer;
    if (is_integer) {
        long value = strtol(end + 1, &end, 10);
        out->integer = (int)value;
    } else {
        out->real = strtod(end + 1, &end);
    }
    return *end == '\0';
}

static void *resolve(void *library, const char *name, int *missing)
{
    void *symbol = dlsym(library, name);
    if (symbol == NULL) {
        fprintf(stderr, "fmi2_host: cannot resolve %s: %s\n", name, dlerror());
        *missing = 1;
    }
    return symbol;
}

/* Returns 1 when status is an error (after printing what failed). */
static int failed(fmi2Status status, const char *call)
{
    if (status == fmi2Error || status == fmi2Fatal) {
        fprintf(stderr, "fmi2_host: %s returned fmi2%s\n", call, status == fmi2Error ? "Error" : "Fatal");
        return 1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    Assignment sets[MAX_ITEMS];
    int n_sets = 0;
    fmi2ValueReference outputs[MAX_ITEMS];
    fmi2Real values[MAX_ITEMS];
    size_t n_outputs = 0;
    const char *instance_name = "host";
    const char *libpython = NULL;
    int i;

    for (i = 1; i < argc && argv[i][0] == '-' && argv[i][1] != '\0'; i += 2) {
        const char *option = argv[i];
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        if (value == NULL || option[2] != '\0')
            return usage(argv[0]);
        if (n_sets >= MAX_ITEMS && (option[1] == 'p' || option[1] == 'P' || option[1] == 's')) {
            fprintf(stderr, "fmi2_host: more than %d assignments\n", MAX_ITEMS);
            return 1;
        }
        if (option[1] == 'p' || option[1] == 'P') {
            if (!parse_assignment(value, -1, option[1] == 'P', &sets[n_sets++])) {
                fprintf(stderr, "fmi2_host: bad assignment %s %s\n", option, value);
                return 1;
            }
        } else if (option[1] == 's') {
            char *colon;
            long step = strtol(value, &colon, 10);
            if (colon == value || *colon != ':' || step < 0 || !parse_assignment(colon + 1, step, 0, &sets[n_sets++])) {
                fprintf(stderr, "fmi2_host: bad assignment -s %s (expected K:VR=VALUE)\n", value);
                return 1;
            }
        } else if (option[1] == 'o') {
            const char *p = value;
            while (*p) {
                char *end;
                unsigned long vr = strtoul(p, &end, 10);
                if (end == p || n_outputs >= MAX_ITEMS || (*end != ',' && *end != '\0')) {
                    fprintf(stderr, "fmi2_host: bad output list -o %s\n", value);
                    return 1;
                }
                outputs[n_outputs++] = (fmi2ValueReference)vr;
                p = *end == ',' ? end + 1 : end;
            }
        } else if (option[1] == 'n') {
            instance_name = value;
        } else if (option[1] == 'l') {
            libpython = value;
        } else {
            return usage(argv[0]);
        }
    }
    if (argc - i != 5 || n_outputs == 0)
        return usage(argv[0]);

    const char *fmu_dir = argv[i];
    const char *identifier = argv[i + 1];
    const char *guid = argv[i + 2];
    const double h = strtod(argv[i + 3], NULL);
    const long n_steps = strtol(argv[i + 4], NULL, 10);
    if (!(h > 0.0) || n_steps < 0)
        return usage(argv[0]);

    char absolute[PATH_MAX];
    if (realpath(fmu_dir, absolute) == NULL) {
        fprintf(stderr, "fmi2_host: no such folder: %s\n", fmu_dir);
        return 1;
    }
    char library_path[PATH_MAX + 300];
    char resources_uri[PATH_MAX + 300];
    snprintf(library_path, sizeof library_path, "%s/binaries/linux64/%s.so", absolute, identifier);
    snprintf(resources_uri, sizeof resources_uri, "file://%s/resources", absolute);

    if (libpython != NULL && dlopen(libpython, RTLD_NOW | RTLD_GLOBAL) == NULL) {
        fprintf(stderr, "fmi2_host: cannot load %s: %s\n", libpython, dlerror());
        return 2;
    }
    void *library = dlopen(library_path, RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fprintf(stderr, "fmi2_host: cannot load the FMU binary: %s\n", dlerror());
        return 2;
    }
    Fmi2Api fmi;
    int missing = 0;
    fmi.Instantiate = (fmi2InstantiateTYPE *)resolve(library, "fmi2Instantiate", &missing);
    fmi.SetupExperiment = (fmi2SetupExperimentTYPE *)resolve(library, "fmi2SetupExperiment", &missing);
    fmi.EnterInitializationMode =
        (fmi2EnterInitializationModeTYPE *)resolve(library, "fmi2EnterInitializationMode", &missing);
    fmi.ExitInitializationMode =
        (fmi2ExitInitializationModeTYPE *)resolve(library, "fmi2ExitInitializationMode", &missing);
    fmi.SetReal = (fmi2SetRealTYPE *)resolve(library, "fmi2SetReal", &missing);
    fmi.SetInteger = (fmi2SetIntegerTYPE *)resolve(library, "fmi2SetInteger", &missing);
    fmi.GetReal = (fmi2GetRealTYPE *)resolve(library, "fmi2GetReal", &missing);
    fmi.DoStep = (fmi2DoStepTYPE *)resolve(library, "fmi2DoStep", &missing);
    fmi.Terminate = (fmi2TerminateTYPE *)resolve(library, "fmi2Terminate", &missing);
    fmi.FreeInstance = (fmi2FreeInstanceTYPE *)resolve(library, "fmi2FreeInstance", &missing);
    if (missing)
        return 2;

    fmi2CallbackFunctions callbacks = {logger, calloc_memory, free, NULL, NULL};
    fmi2Component c = fmi.Instantiate(instance_name, fmi2CoSimulation, guid, resources_uri, &callbacks,
                                      fmi2False, fmi2True);
    if (c == NULL) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 3;
    }

    int status = 0;
    if (failed(fmi.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment")
        || failed(fmi.EnterInitializationMode(c), "fmi2EnterInitializationMode")) {
        status = 3;
        goto free_instance;
    }
    for (int s = 0; s < n_sets; s++) {
        if (sets[s].step != -1)
            continue;
        fmi2Status result = sets[s].is_integer ? fmi.SetInteger(c, &sets[s].vr, 1, &sets[s].integer)
                                               : fmi.SetReal(c, &sets[s].vr, 1, &sets[s].real);
        if (failed(result, sets[s].is_integer ? "fmi2SetInteger" : "fmi2SetReal")) {
            status = 3;
            goto free_instance;
        }
    }
    if (failed(fmi.ExitInitializationMode(c), "fmi2ExitInitializationMode")) {
        status = 3;
        goto free_instance;
    }

    printf("time");
    for (size_t j = 0; j < n_outputs; j++)
        printf(",vr%u", (unsigned)outputs[j]);
    printf("\n");
    for (long k = 0; k <= n_steps; k++) {
        /* Time in whole steps, never accumulated (as the project's orchestrator). */
        const double t = (double)k * h;
        for (int s = 0; s < n_sets; s++) {
            if (sets[s].step == k && failed(fmi.SetReal(c, &sets[s].vr, 1, &sets[s].real), "fmi2SetReal")) {
                status = 3;
                goto terminate;
            }
        }
        if (failed(fmi.GetReal(c, outputs, n_outputs, values), "fmi2GetReal")) {
            status = 3;
            goto terminate;
        }
        printf("%.17g", t);
        for (size_t j = 0; j < n_outputs; j++)
            printf(",%.17g", values[j]);
        printf("\n");
        if (k == n_steps)
            break;
        fmi2Status result = fmi.DoStep(c, t, h, fmi2True);
        if (result == fmi2Discard) {
            fprintf(stderr, "fmi2_host: fmi2DoStep(%.17g, %.17g) returned fmi2Discard\n", t, h);
            status = 4;
            goto terminate;
        }
        if (failed(result, "fmi2DoStep")) {
            status = 3;
            goto terminate;
        }
    }

terminate:
    fflush(stdout);
    if (failed(fmi.Terminate(c), "fmi2Terminate") && status == 0)
        status = 3;
free_instance:
    fmi.FreeInstance(c);
    /* The library is left to process exit to unload (as most tools do). */
    return status;
}
