/* Callgrind client requests for the emulator's benchmark (make bench): the
 * Python run loop switches instrumentation on for a window of simulated time,
 * so the count is the steady loop's instructions alone (start-up and imports
 * run uninstrumented). Outside valgrind the requests are no-ops. Built into
 * build/host/libstilldeck_cgmark.so by emulator/emulator.mk, loaded by
 * stilldeck_emu/bench_direct.py through cffi (ABI mode). */
#include <valgrind/callgrind.h>

void cgmark_start(void)
{
    CALLGRIND_START_INSTRUMENTATION;
    CALLGRIND_ZERO_STATS;
}

void cgmark_stop(void)
{
    CALLGRIND_DUMP_STATS_AT("window");
    CALLGRIND_STOP_INSTRUMENTATION;
}

int cgmark_running_on_valgrind(void)
{
    return (int)RUNNING_ON_VALGRIND;
}
