/* A minimal FMI 2.0 co-simulation master in C: no Python in the process until the FMU brings it.
 *
 * It is how a C/C++ tool (OMSimulator, a HIL bench, a PLC runtime's simulator) loads an FMU: dlopen
 * the binary, fmi2Instantiate with a logger, set inputs, fmi2DoStep in fixed steps, read outputs,
 * fmi2Terminate, fmi2FreeInstance, dlclose. tests/interfaces/test_fmu_masters.py compiles it with
 * the machine's C compiler and checks that ddh-twin's FMU runs in it (through `ddh-twin fmu-env
 * --exec`) and gives the twin's numbers; docs/usage.md ("In a master's own process") says why the
 * environment is needed.
 *
 *   cc -O1 -o fmi2_host scripts/fmi2_host.c -ldl
 *   fmi2_host UNZIPPED_DIR MODEL_ID GUID STEP_S N_STEPS "VR=VALUE,..." VR_OUT [VR_OUT ...]
 *
 * Prints one line per communication point: t and the outputs (%.17g); the FMU's log on stderr as
 * "log: [status] category: message". Exit 0, or 3 with a one-line reason.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status; /* 0 OK, 1 warning, 2 discard, 3 error, 4 fatal, 5 pending */

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, int, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                      fmi2Boolean, fmi2Real);
typedef fmi2Status (*Simple)(fmi2Component);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*RealIO)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[4096];
    va_list args;
    (void)env;
    (void)name;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "(null message)", args);
    va_end(args);
    fprintf(stderr, "log: [%d] %s: %s\n", status, category ? category : "(null category)", text);
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmi2_host: %s not in the binary\n", name);
        exit(3);
    }
    return f;
}

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: fmi2_host DIR MODEL_ID GUID STEP_S N \"VR=VALUE,...\" VR_OUT...\n");
        return 3;
    }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    double h = atof(argv[4]);
    long n = atol(argv[5]);
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmi2_host: cannot load the FMU's binary: %s\n", dlerror());
        return 3;
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = ((Instantiate)sym(lib, "fmi2Instantiate"))("host", 1, guid, resources, &cb,
                                                                  0, 1);
    if (c == NULL) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 3;
    }
    RealIO set = (RealIO)sym(lib, "fmi2SetReal"), get = (RealIO)sym(lib, "fmi2GetReal");
    DoStep step = (DoStep)sym(lib, "fmi2DoStep");
    if (((SetupExperiment)sym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0) > 1 ||
        ((Simple)sym(lib, "fmi2EnterInitializationMode"))(c) > 1) {
        fprintf(stderr, "fmi2_host: initialisation failed\n");
        return 3;
    }
    char *inputs = strdup(argv[6]);
    for (char *item = strtok(inputs, ","); item != NULL; item = strtok(NULL, ",")) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(item, NULL, 10);
        char *eq = strchr(item, '=');
        fmi2Real value = eq ? atof(eq + 1) : 0.0;
        if (eq == NULL || set(c, &vr, 1, &value) > 1) {
            fprintf(stderr, "fmi2_host: cannot set input %s\n", item);
            return 3;
        }
    }
    free(inputs);
    if (((Simple)sym(lib, "fmi2ExitInitializationMode"))(c) > 1) {
        fprintf(stderr, "fmi2_host: fmi2ExitInitializationMode failed\n");
        return 3;
    }
    int n_out = argc - 7;
    fmi2ValueReference *out = calloc((size_t)n_out, sizeof *out);
    fmi2Real *values = calloc((size_t)n_out, sizeof *values);
    for (int i = 0; i < n_out; i++) out[i] = (fmi2ValueReference)strtoul(argv[7 + i], NULL, 10);
    double t = 0.0;
    for (long k = 0; k <= n; k++) {
        if (k > 0) {
            fmi2Status s = step(c, t, h, 1);
            if (s > 1) {
                fprintf(stderr, "fmi2_host: fmi2DoStep at t = %.17g s returned %d\n", t, s);
                return 3;
            }
            t += h; /* a master that adds up its steps, as many do */
        }
        if (get(c, out, (size_t)n_out, values) > 1) {
            fprintf(stderr, "fmi2_host: fmi2GetReal failed\n");
            return 3;
        }
        printf("%.17g", t);
        for (int i = 0; i < n_out; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    ((Simple)sym(lib, "fmi2Terminate"))(c);
    ((FreeInstance)sym(lib, "fmi2FreeInstance"))(c);
    dlclose(lib);
    free(out);
    free(values);
    return 0;
}
