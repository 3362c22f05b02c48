/* Boot stub (bootloader region, sector 0): picks an application slot and
 * jumps to it. The slot named by the boot-control sector is tried first, the
 * other one second. A slot is valid when its header magic matches, it is
 * linked for that slot, and its vector table's stack pointer lies in RAM and
 * its reset vector inside the slot. The CAN firmware-update loader that will
 * live in this region later writes the other slot and the boot-control word. */
#include <stdint.h>
#include "../f405_regs.h"
#include "../image_header.h"

extern uint32_t _boot_estack;
void boot_reset(void);

__attribute__((section(".isr_vector"), used))
static const uint32_t boot_vectors[4] = {
    (uint32_t)&_boot_estack, (uint32_t)&boot_reset, (uint32_t)&boot_reset, (uint32_t)&boot_reset,
};

static int slot_valid(uint32_t slot)
{
    const tgt_image_header_t *h = (const tgt_image_header_t *)(uintptr_t)(slot + TGT_IMAGE_HDR_OFFSET);
    const uint32_t *vec = (const uint32_t *)(uintptr_t)slot;
    uint32_t sp = vec[0], pc = vec[1] & ~1u;
    if (h->magic != TGT_IMAGE_MAGIC || h->hdr_version != 1u || h->slot_origin != slot) return 0;
    if (h->image_end <= slot || h->image_end > slot + TGT_SLOT_SIZE) return 0;
    if (sp <= TGT_RAM_START || sp > TGT_RAM_END) return 0;
    if (pc < slot || pc >= h->image_end) return 0;
    return 1;
}

__attribute__((noreturn)) static void jump(uint32_t slot)
{
    const uint32_t *vec = (const uint32_t *)(uintptr_t)slot;
    REG32(SCB_BASE + SCB_VTOR) = slot;
    __asm volatile("dsb\n isb\n msr msp, %0\n bx %1\n" : : "r"(vec[0]), "r"(vec[1]) : "memory");
    __builtin_unreachable();
}

__attribute__((noreturn)) void boot_reset(void)
{
    uint32_t first = TGT_SLOT_A, second = TGT_SLOT_B;
    if (*(const volatile uint32_t *)(uintptr_t)TGT_BCTL_ADDR == TGT_BCTL_PREFER_B) {
        first = TGT_SLOT_B;
        second = TGT_SLOT_A;
    }
    if (slot_valid(first)) jump(first);
    if (slot_valid(second)) jump(second);
    for (;;) __asm volatile("wfi");   /* nothing to run; stays in reset-safe state */
}
